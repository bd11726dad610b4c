"""Whether a scene's time step can run, before it does: a fixed step (run.timestep) above the stable
one is refused naming both, one above the automatic step warned of; a step so small that a single
LAMMPS run command would need more steps than LAMMPS counts is refused naming the key."""
from __future__ import annotations

from ..scene import SceneError

MAX_RUN_STEPS = 2**31 - 1  # a LAMMPS `run N` takes a 32-bit N


def check_fixed_step(run: dict, limits: dict) -> str | None:
    """None, or the warning for a fixed step above the automatic one; SceneError above the stable
    step (the smallest of ``limits``, sqrt(m / sum k) over the bodies integrated: docs/model.md)."""
    if run["timestep"] == "auto" or not limits:
        return None
    dt = float(run["timestep"])
    name = min(limits, key=limits.get)
    stable = limits[name]
    auto = run["timestep_safety"] * stable
    if dt > stable and not run["timestep_unchecked"]:
        raise SceneError(f"run.timestep = {dt!r}: above the stable step {stable:.3g} s of this fibre ({name} limit; "
                         f"the automatic step is {auto:.3g} s); allowed: <= {stable:.3g}, or \"auto\", or "
                         "run.timestep_unchecked = true to run it anyway")
    if dt > auto:
        return (f"run.timestep = {dt:.3g} s is above the automatic step {auto:.3g} s ({run['timestep_safety']:g} x the "
                f"{name} limit {stable:.3g} s): stable in the estimate, with less margin")
    return None


def check_steps(steps: int, what: str) -> int:
    if steps > MAX_RUN_STEPS:
        raise SceneError(f"run.timestep: {what} would take {steps} steps, more than LAMMPS counts in one run "
                         f"({MAX_RUN_STEPS}); allowed: a larger run.timestep (or \"auto\")")
    return steps
