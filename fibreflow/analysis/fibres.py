"""Fibres of one dump frame as the analysis sees them: each a chain of spherocylinder segments of
radius d/2 through its sphere centres (the solid fibre, not the union of its spheres)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import unit


@dataclass
class FibreFrame:
    x: np.ndarray  # (N, 3) sphere centres, m (float64)
    fibre: np.ndarray  # (N,) fibre id of each sphere
    elem: np.ndarray  # (N,) element index of each sphere
    d: float
    n_elem: int

    @classmethod
    def from_arrays(cls, ids, fibre, elem, x, released, d, n_elem) -> "FibreFrame":
        """Spheres sorted by (fibre, id); parked (unreleased) fibres left out."""
        keep = np.asarray(released, float) > 0.5
        order = np.lexsort((np.asarray(ids)[keep], np.asarray(fibre)[keep]))
        return cls(np.asarray(x, float)[keep][order], np.asarray(fibre)[keep][order].astype(int),
                   np.asarray(elem)[keep][order].astype(int), float(d), int(n_elem))

    @classmethod
    def from_elements(cls, ids, fibre, elem, a, b, released, d, n_elem) -> "FibreFrame":
        """The reference engine's dump: one row per element with its axis end points a and b. Each
        element becomes the two sphere centres a and b (a joint's gap is a segment of its own)."""
        ids = np.asarray(ids)
        two = lambda v: np.repeat(np.asarray(v), 2, axis=0)  # noqa: E731
        pts = np.stack([np.asarray(a, float), np.asarray(b, float)], axis=1).reshape(-1, 3)
        pid = (2 * ids[:, None] + np.array([-1, 0])[None, :]).reshape(-1)
        return cls.from_arrays(pid, two(fibre), two(elem), pts, two(released), d, n_elem)

    @classmethod
    def from_table(cls, cols: list[str], data: np.ndarray, n_elem: int = 1) -> "FibreFrame":
        """A frame read as text (fibreflow.dumps.read_frame): sphere rows, or element rows with their
        end points (the reference engine's)."""
        col = {c: data[:, i] for i, c in enumerate(cols)}
        pick = lambda names: data[:, [cols.index(c) for c in names]]  # noqa: E731
        released = col.get("released", np.ones(len(data)))
        d = 2 * float(col["radius"][0])
        if "ax" in col:
            return cls.from_elements(col["id"], col["mol"], col["elem"], pick(("ax", "ay", "az")),
                                     pick(("bx", "by", "bz")), released, d, n_elem)
        return cls.from_arrays(col["id"], col["mol"], col["elem"], pick("xyz"), released, d, n_elem)

    @property
    def fibre_ids(self) -> np.ndarray:
        return np.unique(self.fibre)

    def segments(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(a, b, fibre) of every segment joining consecutive spheres of one fibre."""
        same = self.fibre[1:] == self.fibre[:-1]
        return self.x[:-1][same], self.x[1:][same], self.fibre[:-1][same]

    def centres(self) -> np.ndarray:
        """Centre of each fibre (mean of its sphere centres), in fibre-id order."""
        ids, inv = np.unique(self.fibre, return_inverse=True)
        s = np.zeros((len(ids), 3))
        np.add.at(s, inv, self.x)
        return s / np.bincount(inv)[:, None]

    def _ends(self, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """First and last sphere centre of each fibre among the spheres in ``mask``."""
        ids = self.fibre[mask]
        x = self.x[mask]
        first = np.r_[True, ids[1:] != ids[:-1]]
        last = np.r_[ids[1:] != ids[:-1], True]
        return x[first], x[last]

    def end_to_end(self) -> np.ndarray:
        a, b = self._ends(np.ones(len(self.x), bool))
        return b - a

    def contour_length(self) -> np.ndarray:
        a, b, f = self.segments()
        ids, inv = np.unique(f, return_inverse=True)
        return np.bincount(inv, weights=np.linalg.norm(b - a, axis=1))

    def central_axes(self) -> np.ndarray:
        """Axis of each fibre's central element (element (n_elem + 1) / 2), first to last of its
        spheres: the whole fibre when n_elem = 1 (a rigid fibre)."""
        mid = (self.n_elem + 1) // 2
        a, b = self._ends(self.elem == mid)
        return unit(b - a)
