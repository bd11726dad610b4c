"""All fibres of a scene placed in space as sphere chains (``System``), and the files LAMMPS
reads them from: the data file (atom_style bpm/sphere) and the rigid bodies' infile with each
fibre's exact spherocylinder mass properties (docs/files.md)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ... import mechanics as mech
from .model import FibreModel


@dataclass
class System:
    """All fibres placed: the contents of the LAMMPS data file."""

    model: FibreModel
    x: np.ndarray  # (N, 3)
    fibre: np.ndarray  # fibre id (1-based) of each sphere
    elem: np.ndarray  # element index (1-based) within its fibre
    mass: np.ndarray
    diameter: float
    bonds: np.ndarray  # (n_bonds, 3): type, atom id 1, atom id 2
    axes: np.ndarray  # (n_fibres, 3) unit axis of each fibre (first to last sphere)
    starts: np.ndarray  # (n_fibres, 3) first sphere centre of each fibre
    box: np.ndarray  # (3, 2)
    v: np.ndarray | None = None  # (N, 3) initial velocities, or None for rest
    v_release: np.ndarray | None = None  # (N, 3) velocities given when a parked fibre is released (pour)

    @property
    def n_atoms(self) -> int:
        return len(self.x)

    @property
    def n_fibres(self) -> int:
        return len(self.axes)

    @property
    def body(self) -> np.ndarray:
        """Rigid-body id of each sphere: the element (joints), the fibre (rigid), 0 (beam)."""
        kind = self.model.kind
        if kind == "joints":
            return (self.fibre - 1) * self.model.layout.n_elem + self.elem
        if kind == "rigid":
            return self.fibre.copy()
        return np.zeros_like(self.fibre)


def place_fibres(model: FibreModel, starts: np.ndarray, axes: np.ndarray, box: np.ndarray,
                 velocities: np.ndarray | None = None) -> System:
    """Copies of the fibre with their first sphere at ``starts`` and axes along ``axes``;
    ``velocities`` (one per fibre) are given to every sphere of that fibre."""
    starts = np.atleast_2d(np.asarray(starts, float))
    axes = np.atleast_2d(np.asarray(axes, float))
    axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    lay = model.layout
    nf, ns = len(starts), lay.n_spheres
    x = (starts[:, None, :] + lay.s[None, :, None] * axes[:, None, :]).reshape(-1, 3)
    fibre = np.repeat(np.arange(1, nf + 1), ns)
    elem = np.tile(lay.elem, nf)
    mass = np.tile(model.mass, nf)
    if len(lay.bonds):
        off = (np.arange(nf) * ns)[:, None, None]
        pairs = (lay.bonds[None, :, :] + off + 1).reshape(-1, 2)
        types = np.tile(model.bond_type_of, nf)
        bonds = np.column_stack([types, pairs])
    else:
        bonds = np.zeros((0, 3), int)
    v = None if velocities is None else np.repeat(np.asarray(velocities, float), ns, axis=0)
    return System(model, x, fibre, elem, mass, lay.d, bonds, axes, starts, np.asarray(box, float), v)


def sphere_density(mass: np.ndarray, d: float) -> np.ndarray:
    return mass / (math.pi / 6.0 * d**3)


def _g(v: float) -> str:
    return repr(float(v))


def data_file_text(sys_: System, title: str) -> str:
    """LAMMPS data file, atom_style bpm/sphere (id mol type diameter density x y z), plus the
    custom section Elements read into i_elem (docs/files.md)."""
    n_bt = max(1, len(sys_.model.bond_types))
    rho = sphere_density(sys_.mass, sys_.diameter)
    out = [f"# {title}", "", f"{sys_.n_atoms} atoms", "1 atom types"]
    if len(sys_.bonds):
        out += [f"{len(sys_.bonds)} bonds", f"{n_bt} bond types"]
    out.append("")
    for ax, (lo, hi) in zip("xyz", sys_.box):
        out.append(f"{_g(lo)} {_g(hi)} {ax}lo {ax}hi")
    # molecule id = fibre (contacts inside a fibre are excluded by molecule/intra); the element
    # index is the custom property i_elem; a joints-mode rigid body is (mol - 1) * n_elem + i_elem
    mol = sys_.fibre
    out += ["", "Atoms # bpm/sphere", ""]
    for i in range(sys_.n_atoms):
        x, y, z = sys_.x[i]
        out.append(f"{i + 1} {mol[i]} 1 {_g(sys_.diameter)} {_g(rho[i])} {_g(x)} {_g(y)} {_g(z)}")
    if len(sys_.bonds):
        out += ["", "Bonds", ""]
        for b, (t, i, j) in enumerate(sys_.bonds):
            out.append(f"{b + 1} {t} {i} {j}")
    if sys_.v is not None:
        out += ["", "Velocities", ""]
        for i, (vx, vy, vz) in enumerate(sys_.v):
            out.append(f"{i + 1} {_g(vx)} {_g(vy)} {_g(vz)} 0.0 0.0 0.0")
    if sys_.v_release is None:
        out += ["", "Elements", ""] + [f"{i + 1} {v}" for i, v in enumerate(sys_.elem)]
    else:  # i_elem and the release velocity d_vx0 d_vy0 d_vz0
        out += ["", "Elements", ""] + [f"{i + 1} {e} {_g(vx)} {_g(vy)} {_g(vz)}"
                                       for i, (e, (vx, vy, vz)) in enumerate(zip(sys_.elem, sys_.v_release))]
    return "\n".join(out) + "\n"


def rigid_infile_text(sys_: System, fibres=None, velocities: np.ndarray | None = None) -> str:
    """fix rigid/small infile: exact spherocylinder mass and inertia of each rigid fibre.
    ``fibres``: the (0-based) fibres to list, all by default; ``velocities``: per atom, the system's own
    by default.
    Columns: id mass xcm ycm zcm ixx iyy izz ixy ixz iyz vxcm vycm vzcm lx ly lz ixcm iycm izcm
    (angular momentum zero: fibres start without spin)."""
    m = sys_.model
    half = m.layout.axis_length / 2.0
    fibres = range(sys_.n_fibres) if fibres is None else fibres
    lines = ["# fibreflow rigid bodies: exact spherocylinder mass properties", str(len(fibres))]
    for f in fibres:
        c = sys_.starts[f] + half * sys_.axes[f]
        I = mech.inertia_tensor(m.body, sys_.axes[f])
        # the infile's body velocity overrides the atoms': give the fibre its initial velocity here
        vel = sys_.v if velocities is None else velocities
        v = vel[f * m.layout.n_spheres] if vel is not None else np.zeros(3)
        vals = [m.body.mass, *c, I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2], *v, 0, 0, 0]
        lines.append(f"{f + 1} " + " ".join(_g(v) for v in vals) + " 0 0 0")  # image flags are integers
    return "\n".join(lines) + "\n"
