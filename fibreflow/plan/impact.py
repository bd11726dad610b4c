"""How each fibre meets the bed: its speed and tilt when it first touches anything (another fibre,
the floor or the wall), the fill's energy as the bed receives it.

A fibre in free flight moves its centre of mass exactly ballistically (its joints' forces cancel,
the angular-velocity limit acts on spins only), so the record needs nothing from the contact code:
at every check (``run.check_interval``) each falling fibre's centre velocity is compared with the
ballistic prediction from the check before; the first check where it departs has seen the first
touch, somewhere in that interval. The touch is placed at the interval's middle: speed and height
of fall from the last free state (an error at most g x half the check interval in the speed, 0.05
m/s at the default 0.01 s), tilt (angle of the end-to-end axis to the horizontal) that of the last
free state. Engine-independent: a driver calls ``entered`` as fibres come in and ``observe`` after
every chunk; ``array``/``from_array`` carry it through checkpoints."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

# a centre velocity off the ballistic one by more than this (m/s, and relative) was touched: round-off
# in a free fibre's summed joint forces is some 1e-15 of its speed
ABS_TOL, REL_TOL = 1e-6, 1e-9
COLUMNS = ("free_step", "vx", "vy", "vz", "ax", "ay", "az", "hit_step", "speed", "vz_hit", "tilt_deg")


class ImpactRecord:
    def __init__(self, n_fibres: int, dt: float, g: float, data: np.ndarray | None = None):
        self.dt, self.g = float(dt), float(g)
        if data is None:
            data = np.full((n_fibres, len(COLUMNS)), np.nan)
        self.a = np.array(data, dtype=float)

    # ------------------------------------------------------------ carried in checkpoints
    def array(self) -> np.ndarray:
        return self.a.copy()

    @classmethod
    def from_array(cls, data: np.ndarray, dt: float, g: float) -> "ImpactRecord":
        return cls(len(data), dt, g, data)

    # ------------------------------------------------------------ fed by the driver
    def entered(self, fibres, step: int, v: np.ndarray, axes: np.ndarray) -> None:
        """Fibres let into the simulation at ``step`` with centre velocities ``v`` and axes ``axes``."""
        f = np.atleast_1d(np.asarray(fibres, dtype=int))
        keep = np.isnan(self.a[f, 7])  # a fibre already down is not dropped again
        f = f[keep]
        self.a[f, 0] = step
        self.a[f, 1:4] = np.asarray(v, float).reshape(-1, 3)[keep]
        self.a[f, 4:7] = np.asarray(axes, float).reshape(-1, 3)[keep]

    def observe(self, step: int, active: np.ndarray, v: np.ndarray, axes: np.ndarray) -> int:
        """After a chunk ending at ``step``: every fibre's centre velocity ``v`` and axis ``axes``
        (rows by fibre), ``active`` which are in the simulation. Returns how many touched down."""
        a = self.a
        falling = np.asarray(active, bool) & np.isnan(a[:, 7])
        new = falling & np.isnan(a[:, 0])  # in from the start (a column integrated throughout)
        a[new, 0] = step
        a[new, 1:4], a[new, 4:7] = v[new], axes[new]
        watch = np.flatnonzero(falling & ~new)
        if not len(watch):
            return 0
        t = (step - a[watch, 0]) * self.dt
        pred = a[watch, 1:4].copy()
        pred[:, 2] -= self.g * t
        off = np.linalg.norm(v[watch] - pred, axis=1)
        hit = off > ABS_TOL + REL_TOL * np.linalg.norm(pred, axis=1)
        h, free = watch[hit], watch[~hit]
        vh = a[h, 1:4].copy()
        vh[:, 2] -= self.g * t[hit] / 2  # the touch at the interval's middle
        ax = a[h, 4:7]
        a[h, 7] = (a[h, 0] + step) / 2
        a[h, 8] = np.linalg.norm(vh, axis=1)
        a[h, 9] = vh[:, 2]
        a[h, 10] = np.degrees(np.arcsin(np.clip(np.abs(ax[:, 2]) / np.linalg.norm(ax, axis=1), 0.0, 1.0)))
        a[free, 0] = step
        a[free, 1:4], a[free, 4:7] = v[free], axes[free]
        return int(hit.sum())

    # ------------------------------------------------------------ read out
    def table(self) -> dict:
        """The fibres that touched down: index, time (s), speed and vertical velocity (m/s), tilt
        from the horizontal (degrees), in fibre order."""
        down = np.flatnonzero(~np.isnan(self.a[:, 7]))
        r = self.a[down]
        return {"fibre": down, "time_s": r[:, 7] * self.dt, "speed_m_s": r[:, 8], "vz_m_s": r[:, 9],
                "tilt_deg": r[:, 10]}

    def summary(self) -> dict:
        """summary.json's medians and how many fibres touched down (NaN medians for none)."""
        return summarise(self.table())


def summarise(t: dict) -> dict:
    """How many fibres of a record's table (``ImpactRecord.table``, ``read_csv``) touched down, and
    their median speed and tilt (NaN for none)."""
    n = len(t["fibre"])
    med = (lambda x: float(np.median(x)) if n else math.nan)
    return {"impact_fibres": n, "impact_speed_median_m_s": med(t["speed_m_s"]),
            "impact_tilt_median_deg": med(t["tilt_deg"])}


def write_csv(path, rec: ImpactRecord) -> None:
    """impacts.csv of the run directory (docs/files.md): one row per fibre that touched down."""
    from ..rundir import atomic_write

    t = rec.table()
    lines = ["fibre,time_s,speed_m_s,vz_m_s,tilt_deg"]
    lines += [f"{f},{ts:.6g},{s:.6g},{vz:.6g},{tl:.4g}" for f, ts, s, vz, tl in
              zip(t["fibre"], t["time_s"], t["speed_m_s"], t["vz_m_s"], t["tilt_deg"])]
    atomic_write(path, "\n".join(lines) + "\n")


def read_csv(path) -> dict:
    """impacts.csv back as arrays (the keys of ``ImpactRecord.table``)."""
    rows = Path(path).read_text().splitlines()[1:]
    raw = np.array([r.split(",") for r in rows if r.strip()], float).reshape(-1, 5)
    return {"fibre": raw[:, 0].astype(int), "time_s": raw[:, 1], "speed_m_s": raw[:, 2], "vz_m_s": raw[:, 3],
            "tilt_deg": raw[:, 4]}
