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

from .._numba import configure

configure()  # numba's cache and threads, before numba is imported
from numba import njit  # noqa: E402

from .. import mechanics as mech

NONE = -1e30  # a cell with no fibre
ATTEMPTS = 20  # places a stream's fibre tries when a moving fibre is in the way


@dataclass
class TopMap:
    """Highest axis point (sphere centre or element end) over the cross-section, in square cells."""

    x0: float
    y0: float
    cell: float
    all_top: np.ndarray  # (nx, ny), m
    ground_top: np.ndarray  # (nx, ny): of the points not falling (v_z above -fall_speed): what is there
    fall_top: np.ndarray | None = None  # (nx, ny): of the falling points: fibres just let go, on their way

    @classmethod
    def empty(cls, R: float, cell: float) -> "TopMap":
        n = int(math.ceil(2 * R / cell)) + 1
        return cls(-R, -R, cell, np.full((n, n), NONE), np.full((n, n), NONE), np.full((n, n), NONE))

    @classmethod
    def of_points(cls, R: float, cell: float, x: np.ndarray, z: np.ndarray, falling: np.ndarray) -> "TopMap":
        """From points (x, y in ``x[:, :2]``) with heights z; ``falling`` marks those moving down
        faster than the plan's fall speed."""
        m = cls.empty(R, cell)
        i, j = m._index(x[:, 0], x[:, 1])
        np.maximum.at(m.all_top, (i, j), z)
        np.maximum.at(m.ground_top, (i[~falling], j[~falling]), z[~falling])
        np.maximum.at(m.fall_top, (i[falling], j[falling]), z[falling])
        return m


    def _index(self, x, y):
        n = self.all_top.shape[0]
        i = np.clip(((np.asarray(x) - self.x0) / self.cell).astype(int), 0, n - 1)
        j = np.clip(((np.asarray(y) - self.y0) / self.cell).astype(int), 0, n - 1)
        return i, j

    def window(self, lo: np.ndarray, hi: np.ndarray) -> tuple[slice, slice]:
        (i0, j0), (i1, j1) = self._index(lo[0], lo[1]), self._index(hi[0], hi[1])
        return slice(int(i0), int(i1) + 1), slice(int(j0), int(j1) + 1)

    def dilated(self, which: str, reach: float) -> np.ndarray:
        """The map with every cell taking the highest value within ``reach`` of it: what a fibre
        axis over that cell could touch (two axes touch at a diameter)."""
        from scipy.ndimage import maximum_filter

        k = int(math.ceil(reach / self.cell))
        yy, xx = np.mgrid[-k:k + 1, -k:k + 1]
        disc = (xx * xx + yy * yy) * self.cell * self.cell <= (reach + self.cell) ** 2
        return maximum_filter(getattr(self, which + "_top"), footprint=disc, mode="constant", cval=NONE)

    def cells_of(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._index(xy[:, 0], xy[:, 1])

    def add(self, lo: np.ndarray, hi: np.ndarray, z: float) -> None:
        """A fibre just let go, up to height z over the box lo..hi (on its way down: falling)."""
        w = self.window(lo, hi)
        np.maximum(self.all_top[w], z, out=self.all_top[w])
        np.maximum(self.fall_top[w], z, out=self.fall_top[w])


def approach(z: np.ndarray, vz: np.ndarray, v_fall: float, dt: float) -> np.ndarray:
    """How high a point can reach, seen from a fibre falling at v_fall, over the next dt: its height
    plus what it gains on the fibre (v_z - v_fall, if it closes in). A fibre falling on the same path
    as the waiting one gains nothing; the bed gains the waiting fibre's fall. The column's entry rule
    reads the map of these (``TopMap.all_top``)."""
    return z + np.maximum(vz - v_fall, 0.0) * dt


@njit(cache=True)
def _under(start, u, axis_length, cell, x0, y0, ground, fall):
    """A candidate place of the stream, compiled (it is tried for every waiting fibre at every
    check): the map cells under points of the axis no further apart than a cell seen from above
    (as ``axis_points`` and ``TopMap.cells_of``, to the last bit), each point's height above the
    lowest end-sphere centre, and the highest of ground - rise and of fall - rise over them."""
    m = max(2, int(math.ceil(axis_length * math.hypot(u[0], u[1]) / cell)) + 1)
    step = axis_length / (m - 1)  # numpy.linspace's points: k * step, the last one the end itself
    n = ground.shape[0]
    ii, jj, rise = np.empty(m, np.int64), np.empty(m, np.int64), np.empty(m)
    g_max, f_max = -np.inf, -np.inf
    for k in range(m):
        sk = k * step if k < m - 1 else axis_length
        i = min(max(int((start[0] + sk * u[0] - x0) / cell), 0), n - 1)
        j = min(max(int((start[1] + sk * u[1] - y0) / cell), 0), n - 1)
        ii[k], jj[k], rise[k] = i, j, sk * u[2]
        g_max = max(g_max, ground[i, j] - rise[k])
        f_max = max(f_max, fall[i, j] - rise[k])
    return ii, jj, rise, g_max, f_max


@njit(cache=True)
def _place(due, axes, xy, draws, room, d, axis_length, cell, x0, y0, ground, fall, drop, reach):
    """The stream's attempts for its due fibres, in order (``Feeder._stream``): (placed, first
    end-sphere centres). Attempt 0 is the fibre's planned place ``xy``; attempt a > 0 the place
    drawn from ``draws[q, 2a - 2]`` (radius, out to ``room[q]``) and ``draws[q, 2a - 1]`` (angle). A fibre let go raises
    ``fall`` (in place) over its footprint for the fibres after it. The arithmetic is written in the
    order numpy and Python's math did it before it was compiled: the same places to the bit."""
    n = ground.shape[0]
    k = int(math.ceil(reach / cell))
    placed = np.zeros(len(due), np.bool_)
    starts = np.empty((len(due), 3))
    start0 = np.empty(3)
    for q in range(len(due)):
        u = axes[due[q]]
        half = np.empty(3)
        for c in range(3):
            half[c] = u[c] * axis_length / 2
        for attempt in range(ATTEMPTS):
            if attempt == 0:
                x, y = xy[due[q], 0], xy[due[q], 1]
            else:
                r, ph = room[q] * math.sqrt(draws[q, 2 * attempt - 2]), 2 * math.pi * draws[q, 2 * attempt - 1]
                x, y = r * math.cos(ph), r * math.sin(ph)
            start0[0], start0[1], start0[2] = x - half[0], y - half[1], 0.0 - half[2]
            ci, cj, rise, g_max, f_max = _under(start0, u, axis_length, cell, x0, y0, ground, fall)
            low = max(g_max + d, d / 2) + drop
            if f_max + d < low:
                placed[q] = True
                break
        if not placed[q]:
            continue  # no free place now: the next check
        starts[q, 0], starts[q, 1], starts[q, 2] = start0[0] + 0.0, start0[1] + 0.0, start0[2] + (low - start0[2])
        # the fibre just let go is falling: later fibres of this check keep off it
        for m in range(len(ci)):
            z = low + rise[m]
            for i in range(max(ci[m] - k, 0), min(ci[m] + k + 1, n)):
                for j in range(max(cj[m] - k, 0), min(cj[m] + k + 1, n)):
                    if z > fall[i, j]:
                        fall[i, j] = z
    return placed, starts


def axis_points(start: np.ndarray, axis: np.ndarray, axis_length: float, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """(s, points) along a fibre's axis from its first end-sphere centre, no further apart than a
    cell seen from above."""
    n = max(2, int(math.ceil(axis_length * math.hypot(axis[0], axis[1]) / cell)) + 1)
    s = np.linspace(0.0, axis_length, n)
    return s, start[None, :] + s[:, None] * axis[None, :]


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

    def due(self, t: float, chunk_time: float, tops, vmax: float) -> list[tuple[int, np.ndarray, np.ndarray,
                                                                            np.ndarray]]:
        """(fibre, first end-sphere centre, axis, velocity) of each fibre to enter now, at time t.
        ``tops(v_fall, dt)`` is the engine's TopMap: of the heights themselves for the stream
        (v_fall None), of what each point can reach against a fibre falling at v_fall over dt for the
        column (``approach``)."""
        if self.kind == "stream":
            out = self._stream(t, tops(None, 0.0))
        else:
            out = self._column(t, chunk_time, tops, vmax)
        for f, *_ in out:
            self.waiting[f] = False
            self.entered.append(int(f))
        return out

    def _stream(self, t: float, tops: TopMap):
        """Each due fibre at its planned place, drop_height above whatever is under it that is not
        falling (the bed, and fibres toppling or bouncing on it), or, where a falling fibre (one let
        go just before, on its way down) is in the way, at another place of the cross-section drawn
        for it (reproducibly: from the seed, the fibre and the time); if none of ATTEMPTS is free, it
        waits for the next check. A fibre is never let go above a falling one: no towers. The
        attempts are compiled (``_place``); a blocked fibre tries all of them at every check."""
        p, d = self.plan, self.d
        reach = d + tops.cell  # two axes a diameter apart touch; a cell's slack
        ground, fall = tops.dilated("ground", reach), tops.dilated("fall", reach)
        due = np.flatnonzero(self.waiting & (np.asarray(p["arrival"]) <= t + 1e-12))
        if not len(due):
            return []
        # each fibre's other places, drawn for it at this check (numpy's generator, outside numba)
        draws = np.array([np.random.default_rng([int(p["seed"]), int(f), int(round(t * 1e6))]).random(2 * (ATTEMPTS - 1))
                          for f in due])
        # how far out a place may be drawn (Python's math.hypot, as before it was compiled)
        room = np.array([p["R"] - 0.75 * d - 0.5 * self.axis_length * math.hypot(self.axes[f][0], self.axes[f][1])
                         for f in due])
        placed, starts = _place(due, self.axes, np.asarray(p["xy"], float), draws, room, d,
                                self.axis_length, tops.cell, tops.x0, tops.y0, ground, fall, float(p["drop"]), reach)
        return [(int(f), starts[q], self.axes[f], self.v0[f].copy()) for q, f in enumerate(due) if placed[q]]

    def _column(self, t: float, dt: float, tops, vmax: float):
        """Enter each waiting fibre whose lowest point would come within the entry gap of anything
        under it before the next check: every column fibre falls at the same speed v(t), so the map
        is of what each point can gain on that fall (``approach``), and the waiting fibre's own
        acceleration over dt is added to the gap."""
        p, d, g = self.plan, self.d, mech.G_ACCEL
        idx = np.flatnonzero(self.waiting)
        if not len(idx):
            return []
        starts = np.asarray(p["starts"], float)[idx]
        low0 = starts[:, 2] + np.minimum(0.0, self.axes[idx, 2]) * self.axis_length
        low_now = low0 + self.v0[idx, 2] * t - 0.5 * g * t * t
        v_fall = float(self.v0[idx[0], 2] - g * t)  # the same for every fibre of the column
        tm = tops(v_fall, dt)
        reach = tm.all_top
        margin = p["entry_gap"] * d + d + 0.5 * g * dt * dt  # axis points a diameter apart touch
        floor = d / 2 + p["entry_gap"] * d - v_fall * dt + 0.5 * g * dt * dt
        glob = float(reach.max())
        cand = (low_now <= glob + margin) | (low_now <= floor)
        out = []
        dil = None
        drift_max = float(np.hypot(self.v0[:, 0], self.v0[:, 1]).max()) * dt
        for k in np.flatnonzero(cand):
            f = idx[k]
            u = self.axes[f]
            s_now = starts[k] + self.v0[f] * t + np.array([0.0, 0.0, -0.5 * g * t * t])
            if dil is None:
                dil = tm.dilated("all", d + tm.cell + vmax * dt + drift_max)
            sk, pts = axis_points(s_now, u, self.axis_length, tm.cell)
            near = float(np.max(dil[tm.cells_of(pts)] - (sk * u[2] + low0[k] - starts[k, 2])))
            if low_now[k] <= near + margin or low_now[k] <= floor:
                start = starts[k] + self.v0[f] * t + np.array([0.0, 0.0, -0.5 * g * t * t])
                vel = self.v0[f] + np.array([0.0, 0.0, -g * t])
                out.append((int(f), start, u, vel))
        return out
