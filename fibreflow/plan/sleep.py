"""run.sleep's rules, the same for both engines: when a fibre at rest falls asleep, and the
thresholds past which a sleeping one wakes (docs/reference.md and docs/model.md, "Sleeping
fibres"). Pure arithmetic on per-fibre arrays; each engine measures the speeds and contacts."""
from __future__ import annotations

import numpy as np

from ..mechanics import G_ACCEL


def wake_thresholds(run: dict, fibre_mass: float) -> tuple[float, float]:
    """The reference engine's (force, speed) past which a sleeper wakes: a contact's force departing
    by run.sleep_wake_force of the fibre's weights from the one it carried when both its fibres were
    last awake, and contact points struck at twice run.sleep_speed, a quiet fibre's fastest."""
    return run["sleep_wake_force"] * fibre_mass * G_ACCEL, 2.0 * run["sleep_speed"]


def wake_push(run: dict, fibre_mass: float) -> float:
    """The LAMMPS engine's wake threshold, N: run.sleep_wake_push of the fibre's weights, by which
    the force on a sleeping sphere may depart from the one it carried when it fell asleep."""
    return run["sleep_wake_push"] * fibre_mass * G_ACCEL


def fall_asleep(awake: np.ndarray, fastest: np.ndarray, touch: np.ndarray, held: np.ndarray, elapsed: float,
                speed: float, hold_time: float) -> tuple[np.ndarray, np.ndarray]:
    """At a check, ``elapsed`` s after the last: an awake fibre is quiet while its fastest point
    (``fastest``, m/s) is slower than ``speed``; one that is quiet and touches no awake fibre that is
    not (``touch``: (k, 2) fibre indices of touching pairs) has its quiet time ``held`` grow by
    ``elapsed`` (else it starts again from 0); once that reaches ``hold_time`` it sleeps.
    Returns (the new quiet times, the indices of the fibres that fall asleep)."""
    quiet = awake & (fastest < speed)
    restless = awake & ~quiet
    fi, fj = touch[:, 0], touch[:, 1]
    unsettled = np.zeros(len(awake), bool)
    unsettled[fi[restless[fj]]] = True
    unsettled[fj[restless[fi]]] = True
    ok = quiet & ~unsettled
    held = np.where(ok, held + elapsed, 0.0)
    return held, np.flatnonzero(ok & (held >= hold_time - 1e-12))
