"""Packing fraction in the sensor cell and over the whole bed, and its profiles (the paper's
Section 3.3 and Fig. 8), as MDAnalysis analyses over a LAMMPS dump Universe."""
from __future__ import annotations

import math

import numpy as np
from MDAnalysis.analysis.backends import BackendMultiprocessing
from MDAnalysis.analysis.base import AnalysisBase
from MDAnalysis.analysis.results import ResultsGroup

from .fibres import FibreFrame
from .sampling import cylinder_grid, fraction_inside, occupancy


def box_lower(path) -> np.ndarray:
    """Lower box bounds of a LAMMPS dump (its first frame): MDAnalysis moves the box origin to 0,
    fibreflow's positions are relative to the vessel axis and floor."""
    with open(path) as fh:
        for line in fh:
            if line.startswith("ITEM: BOX BOUNDS"):
                return np.array([float(next(fh).split()[0]) for _ in range(3)])
    raise ValueError(f"{path}: no ITEM: BOX BOUNDS")


def frame_fibres(atoms, ts, d: float, n_elem: int, lower=np.zeros(3)) -> FibreFrame:
    released = ts.data.get("released", np.ones(atoms.n_atoms))
    if "ax" in ts.data:  # a reference-engine dump: element end points (extra columns, not shifted)
        a = np.column_stack([ts.data[c] for c in ("ax", "ay", "az")])
        b = np.column_stack([ts.data[c] for c in ("bx", "by", "bz")])
        return FibreFrame.from_elements(atoms.ids, atoms.resids, ts.data["elem"], a, b, released, d, n_elem)
    return FibreFrame.from_arrays(atoms.ids, atoms.resids, ts.data["elem"], atoms.positions.astype(float) + lower,
                                  released, d, n_elem)


BED_GAP = 0.02  # surfaces this many diameters apart touch, for telling which fibres are in the bed


def in_bed(ff: FibreFrame, gap: float = BED_GAP) -> np.ndarray:
    """Which fibres (in fibre-id order) are in the bed: on the floor, or touching one that is (through
    any chain of contacts). A fibre in flight, or bounced clear, is not."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from .orientation import touching

    ids = ff.fibre_ids
    if not len(ids):
        return np.zeros(0, bool)
    idx = {int(f): i for i, f in enumerate(ids)}
    low = np.full(len(ids), np.inf)
    np.minimum.at(low, np.searchsorted(ids, ff.fibre), ff.x[:, 2])
    on_floor = low < ff.d / 2 * (1.0 + 2 * gap)
    pairs = np.array([[idx[int(a)], idx[int(b)]] for a, b in touching(ff, gap)], int).reshape(-1, 2)
    n = len(ids)  # node n is the floor
    rows = np.concatenate([pairs[:, 0], np.flatnonzero(on_floor)])
    cols = np.concatenate([pairs[:, 1], np.full(on_floor.sum(), n)])
    g = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n + 1, n + 1))
    _, label = connected_components(g, directed=False)
    return label[:n] == label[n]


def bed_height(ff: FibreFrame) -> float:
    """H: the highest centre of a fibre in the bed (``in_bed``) above the floor (the paper's whole-bed
    measure: a fibre bounced above the bed does not raise it)."""
    if not len(ff.x):
        return 0.0
    c = ff.centres()[:, 2]
    bed = in_bed(ff)
    return float(c[bed].max()) if bed.any() else 0.0


def bed_fraction(ff: FibreFrame, R: float, H: float) -> float:
    """Fibre volume below H over pi R^2 H. A fibre crossing H counts with the part of its volume
    below H: each segment's cylinder by the share of its axis below H, each end cap if its centre is."""
    if H <= 0:
        return 0.0
    r = ff.d / 2.0
    a, b, _ = ff.segments()
    za, zb = a[:, 2], b[:, 2]
    lo, hi = np.minimum(za, zb), np.maximum(za, zb)
    share = np.where(hi - lo > 1e-15, np.clip((H - lo) / np.maximum(hi - lo, 1e-15), 0.0, 1.0),
                     (lo <= H).astype(float))
    vol = np.sum(math.pi * r * r * np.linalg.norm(b - a, axis=1) * share)
    first = np.r_[True, ff.fibre[1:] != ff.fibre[:-1]]
    last = np.r_[ff.fibre[1:] != ff.fibre[:-1], True]
    caps = (ff.x[first, 2] <= H).sum() + (ff.x[last, 2] <= H).sum()
    vol += caps * (2.0 / 3.0) * math.pi * r**3
    return float(vol / (math.pi * R * R * H))


class ForkServerBackend(BackendMultiprocessing):
    """MDAnalysis's multiprocessing backend with its pool started by a fork server. A plain fork
    copies this process with its locks as they are, and the reference engine runs numba's threads in
    this very process: a fork made while one of them held a lock left a worker waiting on it for ever
    (a base-case pour on 2 threads hung after writing its summary). The fork server is a fresh
    process with no such threads; its children take the analysis by pickle."""

    def apply(self, func, computations):
        import multiprocessing

        pool = multiprocessing.get_context("forkserver").Pool(processes=self.n_workers)
        try:
            return pool.map(func, computations)
        finally:
            # closed and joined, not terminated: its locks are released before the run exits
            # (terminated, one was left for the resource tracker to report as leaked)
            pool.close()
            pool.join()


def worker_pool_backend(n_workers: int) -> ForkServerBackend:
    """The backend the series' frames are split over N processes with (ForkServerBackend)."""
    return ForkServerBackend(n_workers=n_workers)


class PackingFraction(AnalysisBase):
    """Per frame: bed height H, whole-bed fraction, and the sensor-cell fraction as the share of
    grid points (spacing ``spacing``, ``grids`` grids with offsets jittered from ``seed``) inside any
    fibre, with the scatter of the grids as its uncertainty (standard error of their mean).

    results: bed_height, vf_bed, vf_sensor, vf_sensor_err, vf_sensor_grids (frames x grids), steps,
    n_points (per grid, last frame). Frames are independent: ``run(backend=worker_pool_backend(N),
    unsupported_backend=True)`` (or MDAnalysis's own ``backend="multiprocessing"``) splits them over
    N processes and gives the same results."""

    _analysis_algorithm_is_parallelizable = True

    @classmethod
    def get_supported_backends(cls):
        return ("serial", "multiprocessing")

    def __init__(self, universe, *, d, n_elem, R, spacing, cell_radius_fraction=0.5, cell_z=(0.25, 0.75),
                 grids=5, seed=1, lower=np.zeros(3), **kwargs):
        super().__init__(universe.trajectory, **kwargs)
        self.lower = np.asarray(lower, float)
        self.atoms = universe.atoms
        self.d, self.n_elem, self.R, self.h = d, n_elem, R, spacing
        self.fr, self.cell_z, self.grids = cell_radius_fraction, cell_z, grids
        # the same jitter for every frame, drawn here so that every worker of a parallel run has it
        self.offsets = np.random.default_rng(seed).uniform(0.0, self.h, (self.grids, 3))

    _PER_FRAME = ("bed_height", "vf_bed", "vf_sensor_grids", "steps", "n_points")

    def _prepare(self):
        for k in self._PER_FRAME:
            self.results[k] = []

    def _get_aggregator(self):
        return ResultsGroup(lookup={k: ResultsGroup.flatten_sequence for k in self._PER_FRAME})

    def _single_frame(self):
        ff = frame_fibres(self.atoms, self._ts, self.d, self.n_elem, self.lower)
        H = bed_height(ff)
        a, b, _ = ff.segments()
        vals, counts = [], []
        for off in self.offsets:
            v, n = fraction_inside(a, b, self.d / 2.0, self.fr * self.R, self.cell_z[0] * H, self.cell_z[1] * H,
                                   self.h, off)
            vals.append(v)
            counts.append(n)
        r = self.results
        r.bed_height.append(H)
        r.steps.append(int(self._ts.data["step"]))  # the dump's own step: no second pass to read it
        r.vf_bed.append(bed_fraction(ff, self.R, H))
        r.vf_sensor_grids.append(vals)
        r.n_points.append(int(np.mean(counts)))

    def _conclude(self):
        r = self.results
        cell = np.array(r.vf_sensor_grids, float).reshape(-1, self.grids)
        r.bed_height = np.array(r.bed_height, float)
        r.vf_bed = np.array(r.vf_bed, float)
        r.vf_sensor_grids = cell
        r.vf_sensor = cell.mean(axis=1)
        r.vf_sensor_err = cell.std(axis=1, ddof=1) / math.sqrt(cell.shape[1])
        r.times = np.array(self.times)
        r.steps = np.array(r.steps, dtype=np.int64)
        r.n_points = int(r.n_points[-1]) if len(r.n_points) else 0


def profiles(ff: FibreFrame, R: float, H: float, spacing: float, bins: int, offset: np.ndarray) -> dict:
    """Vertical (over 0..H, the whole cross-section) and radial (over 0..R, for H/4 < z < 3H/4)
    packing-fraction profiles from one grid of sample points."""
    a, b, _ = ff.segments()
    origin, n, mask, (x, y, z) = cylinder_grid(R, 0.0, H, spacing, offset)
    occ = occupancy(a, b, ff.d / 2.0, origin, spacing, n) & mask
    zb = np.linspace(0.0, H, bins + 1)
    iz = np.clip(np.digitize(z, zb) - 1, 0, bins - 1)
    vz = (np.bincount(iz, weights=occ.sum(axis=(0, 1)), minlength=bins)
          / np.maximum(np.bincount(iz, weights=mask.sum(axis=(0, 1)), minlength=bins), 1))
    rb = np.linspace(0.0, R, bins + 1)
    mid = (z > H / 4) & (z < 3 * H / 4)
    rr = np.hypot(x[:, None], y[None, :])
    ir = np.clip(np.digitize(rr, rb) - 1, 0, bins - 1)
    vr = (np.bincount(ir.ravel(), weights=occ[:, :, mid].sum(axis=2).ravel(), minlength=bins)
          / np.maximum(np.bincount(ir.ravel(), weights=mask[:, :, mid].sum(axis=2).ravel(), minlength=bins), 1))
    return {"z_edges": zb, "vf_z": vz, "r_edges": rb, "vf_r": vr, "n_points": int(mask.sum())}
