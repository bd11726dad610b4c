"""Whether a scene's time step can run, before it does: a fixed step (run.timestep) above the stable
one is refused naming both, one above the automatic step warned of; a step so small that a single
LAMMPS run command would need more steps than LAMMPS counts is refused naming the key."""
from __future__ import annotations

from ..scene import SceneError

MAX_RUN_STEPS = 2**31 - 1  # a LAMMPS `run N` takes a 32-bit N


FLAT = "flat stack"  # the name of the limits of a body in a stack of parallel ones (sphere chains)


def _split(limits: dict) -> tuple[dict, dict]:
    return ({k: v for k, v in limits.items() if FLAT not in k}, {k: v for k, v in limits.items() if FLAT in k})


def auto_step(run: dict, limits: dict) -> tuple[float, str]:
    """The automatic step and the limit that sets it: run.timestep_safety x the smallest limit of a
    body with its joints and four contacts, but never above a flat stack's limit sqrt(m / sum k),
    half of that rarer mode's critical step (docs/model.md, "Time step")."""
    regular, flat = _split(limits)
    name = min(regular, key=regular.get)
    dt = run["timestep_safety"] * regular[name]
    if flat:
        fname = min(flat, key=flat.get)
        if flat[fname] < dt:
            return flat[fname], fname
    return dt, name


def stable_step(limits: dict) -> tuple[float, str]:
    """The largest step a scene may fix: the smallest four-contact limit sqrt(m / sum k), and a flat
    stack's critical step 2 sqrt(m / sum k)."""
    regular, flat = _split(limits)
    cands = {**regular, **{k: 2.0 * v for k, v in flat.items()}}
    name = min(cands, key=cands.get)
    return cands[name], name


def check_fixed_step(run: dict, limits: dict) -> str | None:
    """None, or the warning for a fixed step above the automatic one; SceneError above the stable
    step (``stable_step``: docs/model.md)."""
    if run["timestep"] == "auto" or not limits:
        return None
    dt = float(run["timestep"])
    stable, name = stable_step(limits)
    auto = auto_step(run, limits)[0]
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
