"""What the single-fibre tests (the paper's Figs 2 and 3) measure, the same for both engines: the
static tip deflection and period of the bend test, the reaction torque, twist and period of the
torsion test, read from the series every engine records (docs/files.md)."""
from __future__ import annotations

import math

import numpy as np

from .. import mechanics as mech
from ..scene import Scene

SAMPLES_PER_PERIOD = 200


# ------------------------------------------------------------------ measurement
def read_series(path) -> np.ndarray:
    return np.loadtxt(path, comments="#", ndmin=2)


def period_from_crossings(t: np.ndarray, y: np.ndarray) -> float:
    """Mean spacing of the upward zero crossings of y(t) (linear interpolation)."""
    idx = np.flatnonzero((y[:-1] < 0) & (y[1:] >= 0))
    if len(idx) < 2:
        return float("nan")
    tc = t[idx] - y[idx] * (t[idx + 1] - t[idx]) / (y[idx + 1] - y[idx])
    return float(np.mean(np.diff(tc)))


def damping_from_decay(t: np.ndarray, y: np.ndarray, v: np.ndarray) -> tuple[float, int, float]:
    """Damping ratio of the dominant mode of a free oscillation, the full cycles it is read from,
    and its standard error (nan from 2 cycles).

    Each cycle runs between two upward zero crossings of the velocity v; its amplitude is half the
    range of y within it, which no offset of y's rest value biases. A straight line through
    ln(amplitude) against the cycle's mid time gives the decay rate s = zeta w_n, and with the
    damped angular frequency w_d = 2 pi / (mean cycle): zeta = s / sqrt(s^2 + w_d^2), exact for a
    linear viscous oscillator. Fewer than 2 cycles: nan.
    """
    idx = np.flatnonzero((v[:-1] < 0) & (v[1:] >= 0))
    if len(idx) < 3:
        return float("nan"), max(0, len(idx) - 1), float("nan")
    amp = np.array([0.5 * np.ptp(y[a:b + 1]) for a, b in zip(idx[:-1], idx[1:])])
    mid = 0.5 * (t[idx[:-1]] + t[idx[1:]])
    if np.any(amp <= 0):
        return float("nan"), len(amp), float("nan")
    w_d = 2.0 * math.pi / float(np.mean(np.diff(t[idx])))
    if len(amp) >= 3:
        coef, cov = np.polyfit(mid, np.log(amp), 1, cov=True)
        s_se = float(math.sqrt(cov[0, 0]))
    else:
        coef, s_se = np.polyfit(mid, np.log(amp), 1), float("nan")
    s = -float(coef[0])
    return float(s / math.hypot(s, w_d)), len(amp), s_se / w_d  # d zeta / d s = 1 / w_d for small zeta


def damping_theory(c_over_kb: float, period: float) -> dict:
    """The theory keys of a bend run's first-mode damping: what bending dashpots standing beside
    their springs at c_b / Kb give a mode of that period (mechanics.stiffness_proportional_damping)."""
    return {"damping_ratio_theory": mech.stiffness_proportional_damping(c_over_kb, period),
            "damping_ratio_theory_name": "bending dashpots beside their springs: zeta = pi (c_b / Kb) / period"}


def _damping_fields(out: dict, th: dict, t, y, v) -> dict:
    """The dominant mode's measured damping ratio against the bonds' own law (docs/summary.md).
    A decay the record does not resolve (none, or a standard error over half of it) is null, with why."""
    zeta, cycles, se = damping_from_decay(t, y, v)
    resolved = math.isfinite(zeta) and zeta > 0 and not (math.isfinite(se) and se > 0.5 * zeta)
    out.update(damping_ratio_measured=zeta if resolved else None,
               damping_ratio_se=se if resolved and math.isfinite(se) else None, damping_cycles=cycles)
    if not math.isfinite(zeta):
        out["damping_ratio_note"] = "fewer than two full cycles recorded; record more periods (bend.periods >= 3)"
    elif not resolved:
        out["damping_ratio_note"] = (f"no decay resolved over {cycles} cycles (fit {zeta:.3g}"
                                     + (f" ± {se:.2g}" if math.isfinite(se) else "")
                                     + "): the mode loses less than the cycle-to-cycle scatter; record more periods")
    if "damping_ratio_theory" in th:
        out["damping_ratio_theory"] = th["damping_ratio_theory"]
        out["damping_ratio_theory_name"] = th["damping_ratio_theory_name"]
        out["damping_ratio_relative_error"] = (zeta / th["damping_ratio_theory"] - 1.0
                                               if resolved and th["damping_ratio_theory"] else None)
    return out


def _period_note(out: dict, section: str) -> dict:
    """A period that could not be measured is null, with the reason (summary.json is strict JSON)."""
    if not math.isfinite(out["period_measured"]):
        for k in [k for k in out if k.startswith("period_") and "error" in k] + ["period_measured"]:
            out[k] = None
        out["period_measured_note"] = (f"fewer than two upward zero crossings in the recorded oscillation; "
                                       f"record more periods ({section}.periods >= 2)")
    return out


def measure_bend(rundir, meta) -> dict:
    dyn = read_series(rundir / "bend_dynamic.txt")
    sta = read_series(rundir / "bend_static.txt")
    th = meta["theory"]
    period = period_from_crossings(dyn[:, 1], dyn[:, 3])
    z0 = 0.0
    delta = z0 - sta[-1, 2]
    # settled: over the last tenth of the static phase the tip moved by < 1e-4 of the deflection
    tail = sta[int(0.9 * len(sta)):, 2]
    drift = float(np.ptp(tail)) / abs(delta) if delta else float("inf")
    out = {
        "measured": delta, "measured_name": "static tip deflection, m (downward)",
        "theory": th["theory"], "theory_name": th["theory_name"],
        "relative_error": delta / th["theory"] - 1.0,
        "period_measured": period, "period_theory": th["period_theory"],
        "period_theory_name": th["period_theory_name"],
        "period_relative_error": period / th["period_theory"] - 1.0,
        "static_drift": drift,
        "status": "settled" if drift < 1e-4 else "not_settled",
    }
    if "theory_euler_bernoulli" in th:
        out["theory_euler_bernoulli"] = th["theory_euler_bernoulli"]
        out["relative_error_euler_bernoulli"] = delta / th["theory_euler_bernoulli"] - 1.0
    _damping_fields(out, th, dyn[:, 1], dyn[:, 2], dyn[:, 3])
    return _period_note(out, "bend")


def measure_torsion(rundir, meta, scene: Scene) -> dict:
    """meta: "theory" (period_theory, period_theory_name, period_theory_real_fibre and the twisted
    length), "kind" (joints or beam) and "twist_angle"."""
    sta = read_series(rundir / "torsion_static.txt")
    free = read_series(rundir / "torsion_free.txt")
    th = meta["theory"]
    f = scene["fibre"]
    half = sta[len(sta) // 2:]
    torque_clamp = float(np.mean(half[:, 2]))
    torque_drive = float(np.mean(half[:, 3]))
    torque = 0.5 * (torque_clamp - torque_drive)  # equal and opposite at rest
    twist_theory = mech.shaft_twist(torque, th["length"], f["shear_modulus"], f["diameter"])
    phi = meta["twist_angle"]
    period = period_from_crossings(free[:, 1], free[:, 2])
    spread = float(np.std(half[:, 2]) / abs(torque_clamp)) if torque_clamp else float("inf")
    out = {
        "measured": phi, "measured_name": "prescribed twist of the far end, rad",
        "theory": twist_theory,
        "theory_name": ("T (n_elem - 1) L_e / (G J)" if meta["kind"] == "joints" else "T (L - d) / (G J)")
        + " with T the measured reaction torque",
        "relative_error": phi / twist_theory - 1.0 if twist_theory else float("inf"),
        "torque_clamp": torque_clamp, "torque_drive": torque_drive,
        "period_measured": period, "period_theory": th["period_theory"],
        "period_theory_name": th["period_theory_name"],
        "period_relative_error": period / th["period_theory"] - 1.0,
        "period_theory_real_fibre": th["period_theory_real_fibre"],
        "period_relative_error_real_fibre": period / th["period_theory_real_fibre"] - 1.0,
        "torque_oscillation": spread,
        "status": "settled" if spread < 0.05 else "not_settled",
    }
    return _period_note(out, "torsion")
