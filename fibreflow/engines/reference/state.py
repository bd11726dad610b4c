"""The reference engine's state: every array the kernels need, stepping, energies, and
checkpoints (a state saved and loaded goes on bit for bit as if never stopped)."""
from __future__ import annotations

import os
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from . import kernels as kn
from .model import N_PARAMS, P_H, P_IAX, P_ITR, P_M, RefModel


@dataclass
class State:
    x: np.ndarray  # (N, 3) element centres, m
    u: np.ndarray  # (N, 3) unit axes
    p: np.ndarray  # (N, 3) unit reference direction normal to the axis (for twist)
    v: np.ndarray  # (N, 3) velocities, m/s
    L: np.ndarray  # (N, 3) angular momenta about the centre, space frame, kg m^2/s
    fibre: np.ndarray  # (N,) fibre id (1-based)
    elem: np.ndarray  # (N,) element index in the fibre (1-based)
    active: np.ndarray  # (N,) uint8: 1 once released (in contact, integrated), 2 asleep (run.sleep), 0 not yet
    mode: np.ndarray  # (N,) int8: 0 free, 1 held, 2 turned about its axis
    joints: np.ndarray  # (J, 2) element indices joined (end b of the first to end a of the second)
    prm: np.ndarray  # kernel parameters (model.params)
    step: int = 0
    w: np.ndarray | None = None
    F: np.ndarray | None = None
    T: np.ndarray | None = None
    pairs: np.ndarray | None = None
    npairs: int = 0
    phist: np.ndarray | None = None
    whist: np.ndarray | None = None
    xb: np.ndarray | None = None
    ub: np.ndarray | None = None
    stats: np.ndarray | None = None
    stale: int = 2  # before the next step: 2 rebuild the neighbour list and forces, 1 the forces, 0 nothing
    impact: np.ndarray | None = None  # (fibres, k) a pour's impact record (plan.impact), kept in checkpoints
    quiet: np.ndarray | None = None  # (N,) run.sleep: how long each element's fibre has been quiet, s
    slept: int = 0  # run.sleep: element-steps spent asleep
    live: int = 0  # element-steps of elements in the simulation (awake or asleep)
    wakes: int = 0  # run.sleep: fibres woken

    def __post_init__(self):
        n = len(self.x)
        for name in ("w", "F", "T", "xb", "ub"):
            if getattr(self, name) is None:
                setattr(self, name, np.zeros((n, 3)))
        if self.pairs is None:
            self.pairs = np.zeros((16, 2), np.int64)
            self.phist = np.zeros((16, kn.NH))
        if self.whist is None:
            self.whist = np.zeros((n, 4, 3))
        if self.stats is None:
            self.stats = np.zeros(kn.N_STATS)
        if self.impact is None:  # none yet (or a checkpoint from before the record): the driver starts one
            self.impact = np.zeros((0, 0))
        if self.quiet is None:
            self.quiet = np.zeros(n)
        if self.phist.shape[1] < kn.NH:  # a checkpoint from before the wake's reference force: none yet
            self.phist = np.concatenate([self.phist, np.zeros((len(self.phist), kn.NH - self.phist.shape[1]))], axis=1)
        self.prm = np.asarray(self.prm, float)
        if len(self.prm) < N_PARAMS:  # a checkpoint from before a parameter existed: it is off (0)
            self.prm = np.concatenate([self.prm, np.zeros(N_PARAMS - len(self.prm))])
        self.wake = np.zeros(n, np.uint8)  # the kernels' flags of sleepers to wake (scratch, not saved)
        self.active = np.ascontiguousarray(self.active, np.uint8)
        self.mode = np.ascontiguousarray(self.mode, np.int8)
        self.joints = np.ascontiguousarray(np.asarray(self.joints, np.int64).reshape(-1, 2))
        self.fibre = np.ascontiguousarray(self.fibre, np.int64)

    @property
    def n(self) -> int:
        return len(self.x)

    def run(self, nsteps: int, par: bool = False) -> None:
        """nsteps of the integrator; stats[0:4] keep the worst values since the last reset. With
        ``par`` on numba's threads (numba.set_num_threads), the same to the bit (threads.py). A
        sleeping fibre pushed awake (kernels.py, "Sleep") is woken at the end of that step and the
        steps go on with it."""
        left = int(nsteps)
        first = True
        while left > 0 or first:  # run(0): the forces of the state as it is (after a change, rebuilt)
            first = False
            asleep, live = int(np.count_nonzero(self.active == 2)), int(np.count_nonzero(self.active))
            self.pairs, self.npairs, self.phist, done = kn.advance(
                left, self.x, self.u, self.p, self.v, self.L, self.w, self.F, self.T, self.active, self.mode,
                self.fibre, self.joints, self.pairs, self.npairs, self.phist, self.whist, self.xb, self.ub,
                self.prm, self.stats, int(self.stale), bool(par), self.wake)
            self.stale = 0
            self.step += int(done)
            left -= int(done)
            self.slept += asleep * int(done)
            self.live += live * int(done)
            if self.wake.any():
                self.wake_fibres(np.unique(self.fibre[self.wake > 0]))

    def wake_fibres(self, fibres) -> None:
        """Wake these fibres (ids): every element of each is integrated again from the next step,
        at rest where it slept; the forces on them are computed again first."""
        on = np.isin(self.fibre, fibres) & (self.active == 2)
        if on.any():
            self.active[on] = 1
            self.quiet[on] = 0.0
            self.wakes += len(np.unique(self.fibre[on]))
            self.stale = max(int(self.stale), 1)

    def sleep_fibres(self, fibres) -> None:
        """Put these fibres (ids) to sleep: their elements stop where they are, at rest."""
        on = np.isin(self.fibre, fibres) & (self.active == 1)
        self.active[on] = 2
        self.v[on] = 0.0
        self.L[on] = 0.0
        self.w[on] = 0.0

    def refresh(self) -> None:
        """After a change made from outside (release, mode, velocities): rebuild at the next run."""
        self.stale = 2

    # ---------------------------------------------------------------- derived quantities
    def omega(self) -> np.ndarray:
        i_ax, i_tr = self.prm[P_IAX], self.prm[P_ITR]
        lu = np.einsum("ij,ij->i", self.L, self.u) * (1.0 / i_ax - 1.0 / i_tr)
        return self.L / i_tr + lu[:, None] * self.u

    def ends(self) -> tuple[np.ndarray, np.ndarray]:
        h = self.prm[P_H]
        return self.x - h * self.u, self.x + h * self.u

    def kinetic_energy(self, mask=None) -> float:
        m = self.prm[P_M]
        mask = self.active.astype(bool) if mask is None else mask
        lin = 0.5 * m * np.einsum("ij,ij->i", self.v, self.v)
        rot = 0.5 * np.einsum("ij,ij->i", self.L, self.omega())
        return float((lin + rot)[mask].sum())

    def elastic_energy(self) -> float:
        """Springs of contacts and joints at the state's forces (computed with them)."""
        return float(self.stats[4])

    def momentum(self) -> tuple[np.ndarray, np.ndarray]:
        """Total linear momentum and angular momentum about the origin of the active elements."""
        a = self.active.astype(bool)
        m = self.prm[P_M]
        P = m * self.v[a].sum(axis=0)
        Lo = (np.cross(self.x[a], m * self.v[a]) + self.L[a]).sum(axis=0)
        return P, Lo

    # ---------------------------------------------------------------- checkpoints
    def save(self, path: Path, extra: dict | None = None) -> None:
        """All arrays (and ``extra`` counters) to an .npz, written to a temporary name and renamed."""
        path = Path(path)
        data = {f.name: getattr(self, f.name) for f in fields(self)}  # wake: scratch, not a field
        data = {k: np.asarray(v) for k, v in data.items()}
        tmp = path.with_name(f".{path.name}.tmp")
        with open(tmp, "wb") as fh:
            np.savez(fh, **data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: Path) -> "State":
        with np.load(path) as z:
            kw = {k: z[k] for k in z.files}
        for k in ("step", "npairs", "slept", "live", "wakes"):
            if k in kw:
                kw[k] = int(kw[k])
        kw["stale"] = 2 if kw["stale"].dtype == bool and bool(kw["stale"]) else int(kw["stale"])  # bool before sleep
        return cls(**kw)


def fibre_elements(model: RefModel, starts: np.ndarray, axes: np.ndarray, velocities=None) -> dict:
    """Element centres, axes and reference directions of fibres whose first end-sphere centre is at
    ``starts`` and axis along ``axes``; each fibre's elements in order, joined end to end."""
    starts = np.atleast_2d(np.asarray(starts, float))
    axes = np.atleast_2d(np.asarray(axes, float))
    axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    nf, ne = len(starts), model.n_elem
    s = (np.arange(ne) + 0.5) * model.L_e
    x = (starts[:, None, :] + s[None, :, None] * axes[:, None, :]).reshape(-1, 3)
    u = np.repeat(axes, ne, axis=0)
    # reference direction: normal to the axis, the same for every element of a fibre (no twist)
    helper = np.where(np.abs(axes[:, [0]]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    pr = np.cross(axes, helper)
    pr /= np.linalg.norm(pr, axis=1, keepdims=True)
    p = np.repeat(pr, ne, axis=0)
    fibre = np.repeat(np.arange(1, nf + 1), ne)
    elem = np.tile(np.arange(1, ne + 1), nf)
    first = np.arange(nf)[:, None, None] * ne
    joints = (first + np.column_stack([np.arange(ne - 1), np.arange(1, ne)])[None]).reshape(-1, 2)
    v = np.zeros((nf * ne, 3)) if velocities is None else np.repeat(np.asarray(velocities, float), ne, axis=0)
    return {"x": x, "u": u, "p": p, "v": v, "L": np.zeros_like(x), "fibre": fibre, "elem": elem, "joints": joints}
