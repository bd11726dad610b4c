"""The pour's plan, the same for both engines: which fibres form each layer, when the next is let
go, how often the run is checked, dumped and checkpointed, and its stops (docs/model.md,
"Pouring"). An engine adds its own index ranges and keeps the result as plan.json."""
from __future__ import annotations

import math

import numpy as np

from .. import mechanics as mech
from ..scene import Scene
from .fibre import FibreSpec
from .fill import column_plan, layout, stream_plan

# the fill ends when the kinetic energy per fibre has fallen to this fraction of its peak: the last
# layer has landed
FILL_END_FRACTION = 0.02
# the overlap the paper designs its contact stiffness for (Appendix A), over d: a warning above it
WARN_OVERLAP = 0.05


def fall_steps(scene: Scene, drop: float, dt: float) -> int:
    """Steps a layer released at pour.initial_speed takes to fall ``drop`` under gravity."""
    u0 = scene["pour"]["initial_speed"]
    return math.ceil((-u0 + math.sqrt(u0 * u0 + 2 * mech.G_ACCEL * drop)) / mech.G_ACCEL / dt)


def layer_fibres(layer_of: np.ndarray) -> list[dict]:
    """Each layer's fibres (a contiguous range [first, last), fibres are ordered by layer)."""
    out = []
    for k in range(int(layer_of.max()) + 1 if len(layer_of) else 0):
        fib = np.flatnonzero(layer_of == k)
        out.append({"fibres": [int(fib[0]), int(fib[-1]) + 1], "n_fibres": int(len(fib))})
    return out


def pour_plan(scene: Scene, spec: FibreSpec, dt: float) -> dict:
    """Everything the pour's rules (plan.rules.PourMonitor) and an engine's driver need, for the
    time step ``dt``: release, fill end, cadence, stops. The engine adds "layers" with its own
    index ranges (from ``layer_fibres``)."""
    run, st, pr = scene["run"], scene["settle"], scene["pour"]
    pl = layout(scene)
    u0 = pr["initial_speed"]
    chunk = max(1, round(run["check_interval"] / dt))
    return {
        "timestep": dt, "d": spec.d, "R": pl["R"], "drop": pl["drop"],
        # the next layer is released when the kinetic energy per fibre is below release_fraction of
        # a fibre's energy at impact, and not before it can have fallen its drop height (at the
        # start of a tall fall the kinetic energy is below the bound too)
        "release_ke": pr["release_fraction"] * 0.5 * spec.body.mass * (u0 * u0 + 2 * mech.G_ACCEL * pl["drop"]),
        "release_min_steps": fall_steps(scene, pl["drop"], dt),
        "fill_end_fraction": FILL_END_FRACTION,
        "chunk_steps": chunk,
        # restart files at whole chunks, so that a resumed run checks where the first one did
        "checkpoint_chunks": max(1, round(run["checkpoint_interval"] / dt / chunk)),
        "dump_chunks": max(1, round(run["dump_interval"] / dt / chunk)),
        "dump_every": max(1, round(run["dump_interval"] / dt)),
        "max_steps": math.ceil(run["max_time"] / dt), "hold_steps": math.ceil(st["hold_time"] / dt),
        "ke_per_fibre": st["ke_per_fibre"], "max_speed": st["max_speed"], "quiet_ke": st["quiet_ke_per_fibre"],
        "max_overlap": run["max_overlap"], "warn_overlap": WARN_OVERLAP, "max_bond_strain": run["max_bond_strain"],
        "omega_fill": run["omega_limit_fill"], "omega_settle": run["omega_limit_settle"],
        "fill": pr["fill"], "count": pr["count"], "allow_partial_fill": run["allow_partial_fill"],
        "profile": run["profile"],
        # a column integrated from the start (pour.ballistic = false): every fibre is in from step 0
        "all_in": pr["fill"] == "column" and not pr["ballistic"],
    }


def feed_plan(scene: Scene, spec: FibreSpec) -> dict:
    """What the feeder (plan.feed) of a stream or a column needs, as plan.json keeps it."""
    pr = scene["pour"]
    base = {"fill": pr["fill"], "d": spec.d, "axis_length": spec.axis_length, "drop": pr["drop_height"] * spec.length,
            "entry_gap": pr["entry_gap"], "cell": spec.d, "R": scene["vessel"]["diameter"] / 2.0,
            "seed": scene.data[""]["seed"]}
    if pr["fill"] == "stream":
        sp = stream_plan(scene)
        # falling: moving down faster than half the speed a fibre arrives with, and than half the
        # slowest a fibre let go can have at the next check (v0 + g x check): else a fibre just let
        # go looks like bed there and the next is let go above it (towers, once drop > ~0.05 m)
        impact = math.sqrt(pr["initial_speed"] ** 2 + 2 * mech.G_ACCEL * base["drop"])
        next_check = pr["initial_speed"] + mech.G_ACCEL * scene["run"]["check_interval"]
        return {**base, "xy": sp["xy"], "axes": sp["axes"], "v": sp["v"], "arrival": sp["arrival"],
                "fall_speed": 0.5 * min(impact, next_check), "duration": sp["duration"]}
    cp = column_plan(scene)
    return {**base, "starts": cp["starts"], "axes": cp["axes"], "v": cp["v"], "fall_speed": 1e30,
            "ballistic": pr["ballistic"], "top": cp["top"]}


def omega_limit_text(run: dict, how: str) -> str:
    """summary.json's "omega_limit": how the angular-velocity limit was applied (``how``), or off."""
    if run["omega_limit_fill"] == 0 and run["omega_limit_settle"] == 0:
        return "off"
    return f"{run['omega_limit_fill']:g} rad/s while filling, {run['omega_limit_settle']:g} rad/s after (0 = off), {how}"
