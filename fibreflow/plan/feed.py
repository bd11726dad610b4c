"""Which fibres of a stream or a column enter the simulation at a check, and where: the same for
both engines (docs/model.md, "Pouring"). A fibre not yet in the simulation waits outside it: it
costs nothing, and in free flight it follows an exact ballistic path, so it need not be integrated.

- stream: fibre i is due at its arrival time; it is let go with its initial velocity so that its
  lowest point is pour.drop_height above the highest resting fibre under it (or the floor). If a
  fibre still moving is in the way, it waits for the next check.
- column: every fibre falls from t = 0; one enters, on its ballistic path, at the last check before
  it could come within pour.entry_gap diameters of anything under it (the fastest fibre's
  displacement in a check is added to the gap, so nothing can reach it before it enters).

The engine measures where its fibres are (``TopMap``: the highest axis point in each cell of a grid
over the cross-section, of all fibres and of the resting ones) and places what ``due`` returns."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import mechanics as mech

NONE = -1e30  # a cell with no fibre


@dataclass
class TopMap:
    """Highest axis point (sphere centre or element end) over the cross-section, in square cells."""

    x0: float
    y0: float
    cell: float
    all_top: np.ndarray  # (nx, ny), m
    rest_top: np.ndarray  # (nx, ny): of the fibres that are at rest (slower than the plan's bound)

    @classmethod
    def empty(cls, R: float, cell: float) -> "TopMap":
        n = int(math.ceil(2 * R / cell)) + 1
        return cls(-R, -R, cell, np.full((n, n), NONE), np.full((n, n), NONE))

    @classmethod
    def of_points(cls, R: float, cell: float, x: np.ndarray, z: np.ndarray, resting: np.ndarray) -> "TopMap":
        """From points (x, y in ``x[:, :2]``) with heights z; ``resting`` marks the slow ones."""
        m = cls.empty(R, cell)
        i, j = m._index(x[:, 0], x[:, 1])
        np.maximum.at(m.all_top, (i, j), z)
        np.maximum.at(m.rest_top, (i[resting], j[resting]), z[resting])
        return m

    def _index(self, x, y):
        n = self.all_top.shape[0]
        i = np.clip(((np.asarray(x) - self.x0) / self.cell).astype(int), 0, n - 1)
        j = np.clip(((np.asarray(y) - self.y0) / self.cell).astype(int), 0, n - 1)
        return i, j

    def window(self, lo: np.ndarray, hi: np.ndarray) -> tuple[slice, slice]:
        (i0, j0), (i1, j1) = self._index(lo[0], lo[1]), self._index(hi[0], hi[1])
        return slice(int(i0), int(i1) + 1), slice(int(j0), int(j1) + 1)

    def highest(self, lo: np.ndarray, hi: np.ndarray, resting: bool = False) -> float:
        w = self.window(lo, hi)
        a = (self.rest_top if resting else self.all_top)[w]
        return float(a.max()) if a.size else NONE

    def add(self, lo: np.ndarray, hi: np.ndarray, z: float) -> None:
        """A fibre just let go, up to height z over the box lo..hi (still moving: not resting)."""
        w = self.window(lo, hi)
        np.maximum(self.all_top[w], z, out=self.all_top[w])


def footprint(start: np.ndarray, axis: np.ndarray, axis_length: float, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """The box (x, y) over which a fibre could touch another: its axis's extent widened by ``reach``."""
    end = start + axis * axis_length
    lo = np.minimum(start[:2], end[:2]) - reach
    hi = np.maximum(start[:2], end[:2]) + reach
    return lo, hi


class Feeder:
    """The stream's or the column's entries, checked at each check of the run. ``entered`` (fibre
    indices, kept in checkpoint.json by the pour's monitor) is the whole of its state."""

    def __init__(self, plan: dict, entered: list[int]):
        self.kind = plan["fill"]
        self.d, self.axis_length = plan["d"], plan["axis_length"]
        self.plan = plan
        self.entered = entered
        self.waiting = np.ones(len(plan["axes"]), bool)
        self.waiting[np.asarray(entered, int)] = False
        self.axes = np.asarray(plan["axes"], float)
        self.v0 = np.asarray(plan["v"], float)

    def due(self, t: float, chunk_time: float, tops: TopMap, vmax: float) -> list[tuple[int, np.ndarray, np.ndarray,
                                                                                         np.ndarray]]:
        """(fibre, first end-sphere centre, axis, velocity) of each fibre to enter now, at time t."""
        out = self._stream(t, tops) if self.kind == "stream" else self._column(t, chunk_time, tops, vmax)
        for f, *_ in out:
            self.waiting[f] = False
            self.entered.append(int(f))
        return out

    def _stream(self, t: float, tops: TopMap):
        p, d = self.plan, self.d
        reach = d + tops.cell  # another fibre's radius and ours, and a cell's slack
        out = []
        for f in np.flatnonzero(self.waiting & (np.asarray(p["arrival"]) <= t + 1e-12)):
            u = self.axes[f]
            centre = np.array([*p["xy"][f], 0.0])
            start0 = centre - u * self.axis_length / 2
            lo, hi = footprint(start0, u, self.axis_length, reach)
            bed = tops.highest(lo, hi, resting=True)
            low = max(bed + d, d / 2) + p["drop"]  # the lowest end-sphere centre when let go
            if tops.highest(lo, hi) + d >= low:
                continue  # a moving fibre is where this one would go: the next check
            start = start0 + np.array([0.0, 0.0, low - start0[2] - min(0.0, u[2]) * self.axis_length])
            tops.add(lo, hi, low + u[2] * self.axis_length if u[2] > 0 else low)
            out.append((int(f), start, u, self.v0[f].copy()))
        return out

    def _column(self, t: float, dt: float, tops: TopMap, vmax: float):
        """Enter each waiting fibre whose lowest point, one check ahead on its path, would be within
        the entry gap (plus the fastest fibre's displacement in a check) of anything under it."""
        p, d, g = self.plan, self.d, mech.G_ACCEL
        idx = np.flatnonzero(self.waiting)
        if not len(idx):
            return []
        starts = np.asarray(p["starts"], float)[idx]
        low0 = starts[:, 2] + np.minimum(0.0, self.axes[idx, 2]) * self.axis_length
        ahead = t + dt
        low_ahead = low0 + self.v0[idx, 2] * ahead - 0.5 * g * ahead * ahead
        margin = p["entry_gap"] * d + vmax * dt + d
        floor = d / 2 + margin - d
        glob = float(tops.all_top.max())
        cand = (low_ahead <= glob + margin) | (low_ahead <= floor)
        out = []
        for k in np.flatnonzero(cand):
            f = idx[k]
            u = self.axes[f]
            s_ahead = starts[k] + self.v0[f] * ahead + np.array([0.0, 0.0, -0.5 * g * ahead * ahead])
            drift = float(np.hypot(*self.v0[f, :2])) * dt
            lo, hi = footprint(s_ahead, u, self.axis_length, d + tops.cell + vmax * dt + drift)
            if low_ahead[k] <= tops.highest(lo, hi) + margin or low_ahead[k] <= floor:
                start = starts[k] + self.v0[f] * t + np.array([0.0, 0.0, -0.5 * g * t * t])
                vel = self.v0[f] + np.array([0.0, 0.0, -g * t])
                out.append((int(f), start, u, vel))
        return out
