"""The pour-and-settle scene on the reference engine: the same initial state, layers, release,
fill and settling rules and checks as the LAMMPS engine's worker (docs/model.md, "Pouring"),
with dumps, checkpoints and summary in the same run-directory layout (docs/files.md)."""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from ... import dumps, mechanics as mech
from ... import rundir as rd
from ...plan.fibre import fibre_spec
from ...plan.fill import layout, place
from ...plan.impact import ImpactRecord, write_csv as write_impacts
from ...plan.feed import Feeder, TopMap, approach
from ...plan.pour import feed_plan, layer_fibres, omega_limit_text, pour_plan
from ...plan import sleep as sleep_rule
from ...plan.rules import add_wall_time
from ...scene import Scene
from . import dump
from . import kernels as kn
from .model import P_WAKE, P_WAKEV, P_WLIM, choose_timestep, params, ref_model
from .state import State, fibre_elements


def initial_state(scene: Scene):
    """(state, model, plan) of a pour. Layers: layer 0 at its release height, the rest parked and
    inactive. Stream and column: every fibre waits inactive outside the simulation (a column
    integrated from the start, pour.ballistic = false, has them all active where they start)."""
    m = ref_model(scene)
    axis = m.n_elem * m.L_e
    fill = scene["pour"]["fill"]
    spec = fibre_spec(scene)
    pl = layout(scene)
    R, d = pl["R"], m.d
    feed = feed_plan(scene, spec) if fill != "layers" else None
    if fill == "layers":
        starts, axes, vel, layer_of = place(scene, axis)
        top = pl["top"]
    elif fill == "stream":
        axes, vel = feed["axes"], feed["v"]
        starts = np.column_stack([feed["xy"], np.zeros(len(axes))]) - axes * axis / 2
        layer_of = np.ones(len(axes), int)  # none active until it arrives
        top = scene["vessel"]["height"]
    else:
        starts, axes, vel = feed["starts"], feed["axes"], feed["v"]
        layer_of = np.zeros(len(axes), int) if not feed["ballistic"] else np.ones(len(axes), int)
        top = feed["top"]
    el = fibre_elements(m, starts, axes, vel)
    ne = m.n_elem
    active = np.repeat(layer_of == 0, ne).astype(np.uint8)
    v_release = el["v"].copy()
    el["v"] = np.where(active[:, None] > 0, el["v"], 0.0)
    dt, governs, limits = choose_timestep(scene, m)
    run = scene["run"]
    w_fill = run["omega_limit_fill"]
    prm = params(m, scene, dt, vessel_radius=R, floor=True, gravity=mech.G_ACCEL, omega_limit=w_fill)
    state = State(active=active, mode=np.zeros(len(active)), prm=prm, **el)
    layers = layer_fibres(layer_of) if fill == "layers" else []
    a, b = state.ends()
    for layer in layers:
        lo, hi = layer["fibres"][0] * ne, layer["fibres"][1] * ne  # element index range [lo, hi)
        layer.update(elements=[int(lo), int(hi)], zmin=float(min(a[lo:hi, 2].min(), b[lo:hi, 2].min())))
    plan = pour_plan(scene, spec, dt)
    if run["sleep"]:  # docs/reference.md, "Sleeping fibres"
        state.prm[P_WAKE], state.prm[P_WAKEV] = sleep_rule.wake_thresholds(run, m.body.mass)
        plan["sleep"] = {"speed": run["sleep_speed"], "hold_time": run["sleep_hold_time"],
                         "wake_force": float(state.prm[P_WAKE])}
    plan.update({
        "layers": layers, "feed": feed,
        "warn_bend": math.radians(run["warn_joint_bend_deg"]), "warn_twist": math.radians(run["warn_joint_twist_deg"]),
        "box": [[-R - d, R + d], [-R - d, R + d], [-2 * d, top]],
        "timestep_governs": governs, "timestep_limits": limits,
    })
    return state, m, plan, v_release


def _speeds(state: State) -> tuple[float, float]:
    """(kinetic energy per released fibre, fastest point of any released element)."""
    a = state.active.astype(bool)
    n_f = len(np.unique(state.fibre[a])) if a.any() else 1
    ke = state.kinetic_energy() / n_f
    w = state.omega()
    h = state.prm[2]
    # the fastest point of an element is at most |v| + |w| h (its end)
    vmax = float((np.linalg.norm(state.v, axis=1) + np.linalg.norm(w, axis=1) * h)[a].max()) if a.any() else 0.0
    return ke, vmax


def rest_view(state: State, n_elem: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What the fall-asleep rule reads of a state: which fibres are awake, each fibre's fastest
    point (an element's is |v| + |w| h) and the (k, 2) fibre indices of the pairs in contact."""
    nf = state.n // n_elem
    awake = (state.active.reshape(nf, n_elem) == 1).all(axis=1)
    fast = (np.linalg.norm(state.v, axis=1) + np.linalg.norm(state.omega(), axis=1) * state.prm[2])
    touch = kn.touching(state.x, state.u, state.pairs, state.npairs, state.prm)
    return awake, fast.reshape(nf, n_elem).max(axis=1), state.fibre[state.pairs[:state.npairs][touch]] - 1


def fall_asleep(state: State, n_elem: int, rule: dict, elapsed: float) -> int:
    """run.sleep at a check, ``elapsed`` s after the last (plan.sleep.fall_asleep, the rule both
    engines share). Returns the fibres put to sleep."""
    nf = state.n // n_elem
    awake, fastest, pairs = rest_view(state, n_elem)
    held, fall = sleep_rule.fall_asleep(awake, fastest, pairs, state.quiet.reshape(nf, n_elem)[:, 0], elapsed,
                                        rule["speed"], rule["hold_time"])
    state.quiet[:] = np.repeat(held, n_elem)
    state.sleep_fibres(fall + 1)
    return len(fall)


def _fibre_motion(state: State, n_elem: int) -> tuple[np.ndarray, np.ndarray]:
    """Every fibre's centre velocity (its elements' mean: they weigh the same) and end-to-end axis."""
    a, b = state.ends()
    nf = state.n // n_elem
    v = state.v.reshape(nf, n_elem, 3).mean(axis=1)
    return v, b[n_elem - 1::n_elem] - a[::n_elem]


def _impacts_entered(imp: ImpactRecord, state: State, n_elem: int, fibres) -> None:
    v, ax = _fibre_motion(state, n_elem)
    f = np.asarray(list(fibres), int)
    imp.entered(f, state.step, v[f], ax[f])


def _release(state: State, plan: dict, k: int, v_release: np.ndarray) -> None:
    """Layer k moved down to just above the bed, given its release velocity and made active."""
    layer = plan["layers"][k]
    a, b = state.ends()
    on = state.active.astype(bool)
    zmax = float(max(a[on, 2].max(), b[on, 2].max()))
    shift = zmax + plan["d"] + plan["drop"] - layer["zmin"]
    lo, hi = layer["elements"]
    state.x[lo:hi, 2] += shift
    state.v[lo:hi] = v_release[lo:hi]
    state.L[lo:hi] = 0.0
    state.active[lo:hi] = 1
    state.refresh()


def top_map(state: State, plan: dict, v_fall: float | None = None, dt: float = 0.0) -> TopMap:
    """Where the active elements are, seen from above (plan.feed): points along each axis no further
    apart than a cell, which of them are falling (moving down faster than the plan's fall speed),
    and with ``v_fall`` the heights each point can reach against a fibre falling at that speed."""
    feed = plan["feed"]
    on = np.flatnonzero(state.active)
    if not len(on):
        return TopMap.empty(plan["R"], feed["cell"])
    a, b = state.ends()
    k = max(2, int(math.ceil(2 * state.prm[2] / feed["cell"])) + 1)
    s = np.linspace(0.0, 1.0, k)
    pts = (a[on, None, :] + s[None, :, None] * (b[on] - a[on])[:, None, :]).reshape(-1, 3)
    # the points' vertical speeds: the centre's and the rotation's
    w = state.omega()[on]
    rel = (pts.reshape(len(on), k, 3) - state.x[on, None, :])
    vz = (state.v[on, None, 2] + np.cross(w[:, None, :], rel)[..., 2]).reshape(-1)
    falling = vz < -feed["fall_speed"]
    z = pts[:, 2] if v_fall is None else approach(pts[:, 2], vz, v_fall, dt)
    return TopMap.of_points(plan["R"], feed["cell"], pts, z, falling)


def _feed(state: State, m, plan: dict, feeder: Feeder, mon, vmax: float, chunk_time: float,
          imp: ImpactRecord) -> None:
    """Let the stream's or column's due fibres into the simulation, each on its own path."""
    due = feeder.due(state.step * plan["timestep"], chunk_time, lambda v, dt: top_map(state, plan, v, dt), vmax)
    for f, start, axis, vel in due:
        el = fibre_elements(m, start[None], axis[None], vel[None])
        sl = slice(f * m.n_elem, (f + 1) * m.n_elem)
        for key in ("x", "u", "p", "v", "L"):
            getattr(state, key)[sl] = el[key]
        state.whist[sl] = 0.0
        state.active[sl] = 1
    if due:
        mon.entered_now(state.step)
        state.refresh()
        _impacts_entered(imp, state, m.n_elem, [f for f, *_ in due])


def drive(state: State, model, plan: dict, out: Path, v_release: np.ndarray, resume: dict | None, progress,
          threads: int = 1) -> dict:
    """Chunks until settled, failed or max_steps, by the same rules as the LAMMPS worker
    (fibreflow.plan.rules); checkpoints restart.a.npz and restart.b.npz alternately, then
    checkpoint.json naming the good one. Each chunk on one thread or ``threads``, whichever is
    faster at the time (threads.py: the same result either way)."""
    from ...plan.rules import PourMonitor, WallParts
    from .threads import ThreadChoice

    stepper = ThreadChoice(threads)

    parts = WallParts()
    box = np.array(plan["box"])
    mon = PourMonitor.resume(plan, resume)
    ex = mon.extra
    for k in ("worst_bend", "worst_twist"):
        ex.setdefault(k, 0.0)
    ex.setdefault("warned_joint", False)
    settle_limit = plan["omega_settle"] if plan["omega_settle"] > 0 else math.inf
    if mon.fill_end_step is not None:
        state.prm[P_WLIM] = settle_limit
    feeder = Feeder(plan["feed"], mon.entered) if plan["feed"] and not plan["all_in"] else None
    ne = model.n_elem
    n_fibres = state.n // ne
    imp = ImpactRecord.from_array(state.impact, plan["timestep"], mech.G_ACCEL) if len(state.impact) == n_fibres \
        else ImpactRecord(n_fibres, plan["timestep"], mech.G_ACCEL)
    if not resume:
        on = state.active.reshape(n_fibres, ne).any(axis=1)
        _impacts_entered(imp, state, ne, np.flatnonzero(on))  # layer 1, or a column integrated throughout
        if feeder and mon.filling:
            with parts("fill"):
                _feed(state, model, plan, feeder, mon, 0.0, 0.0, imp)
        with parts("dumps"):
            dump.append_frame(out / rd.DUMP, state, box)
    status, reason = "max_time", "max_time reached before the bed was at rest"
    while state.step < plan["max_steps"]:
        n = min(plan["chunk_steps"], plan["max_steps"] - state.step)
        state.stats[:4] = 0.0
        with parts("steps"):
            stepper.run(state, n)
        ke, vmax = _speeds(state)
        imp.observe(state.step, state.active.reshape(n_fibres, ne).any(axis=1), *_fibre_motion(state, ne))
        ov, bend, twist = float(state.stats[0]), float(state.stats[2]), float(state.stats[3])
        ex["worst_bend"], ex["worst_twist"] = max(ex["worst_bend"], bend), max(ex["worst_twist"], twist)
        progress(state.step, state.step * plan["timestep"], ke, vmax, ov, mon.n_released)
        failed = mon.observe(state.step, ke, vmax, ov, float(state.stats[1]), strain_name="joint opening (of d/2)")
        if mon.chunks % plan["dump_chunks"] == 0:
            with parts("dumps"):
                dump.append_frame(out / rd.DUMP, state, box)
        if failed:
            status, reason = "failed", failed
            break
        if not ex["warned_joint"] and (bend > plan["warn_bend"] or twist > plan["warn_twist"]):
            mon.warn(f"a joint bent {math.degrees(bend):.3g} deg and twisted {math.degrees(twist):.3g} deg at step "
                     f"{state.step}, past run.warn_joint_bend_deg or run.warn_joint_twist_deg")
            ex["warned_joint"] = True
        filling = mon.filling
        if mon.release_due(state.step, ke):
            with parts("fill"):
                _release(state, plan, mon.layers_released, v_release)
                lo, hi = plan["layers"][mon.layers_released]["fibres"]
                _impacts_entered(imp, state, ne, range(lo, hi))
            mon.released(state.step)
        if feeder and mon.filling:
            with parts("fill"):
                _feed(state, model, plan, feeder, mon, vmax, n * plan["timestep"], imp)
        if mon.fill_over(state.step, ke, filling):
            state.prm[P_WLIM] = settle_limit  # from now on the settle limit
        if mon.settled(n, ke, vmax, filling):
            status, reason = "settled", ""
            break
        if plan.get("sleep"):
            fall_asleep(state, ne, plan["sleep"], n * plan["timestep"])
        if mon.checkpoint_due(state.step):
            ck = mon.checkpoint("restart", ".npz", state.step)
            with parts("checkpoints"):
                rd.rotate_checkpoint(out)
                state.impact = imp.array()
                state.save(out / ck["file"])
                rd.write_json(out / rd.CHECKPOINT, ck)
    with parts("dumps"):
        if mon.chunks % plan["dump_chunks"] != 0:  # the last state is always in the dump
            dump.append_frame(out / rd.DUMP, state, box)
        dump.write_final(out / rd.FINAL_DUMP, state, box)
    write_impacts(out / rd.IMPACTS, imp)
    res = mon.result(status, reason, state.step)
    res.update(imp.summary())
    if plan.get("sleep"):
        res.update(sleep_share=round(state.slept / state.live, 4) if state.live else 0.0, wakes=int(state.wakes),
                   asleep_at_end=int((state.active.reshape(-1, ne) == 2).all(axis=1).sum()))
    res["wall_parts_s"] = parts.rounded()
    res.update(stepper.summary())
    res.update(max_joint_bend_deg=math.degrees(ex["worst_bend"]), max_joint_twist_deg=math.degrees(ex["worst_twist"]))
    return res


def run_pour(scene: Scene, out: Path, summary: dict, resume: dict | None, threads: int = 1) -> dict:
    from ...progress import pour_bar

    state, m, plan, v_release = initial_state(scene)
    if resume:
        state = State.load(out / resume["file"])
        dumps.truncate(out / rd.DUMP, resume["step"] + 1)  # frames after the checkpoint come again
        summary["resumed_from_step"] = resume["step"]
        gap = dumps.gap_before(out / rd.DUMP, resume["step"], plan["dump_chunks"] * plan["chunk_steps"])
        if gap:
            summary["resume_warnings"] = [gap]
    else:
        for stale in rd.POUR_OUTPUTS:
            (out / stale).unlink(missing_ok=True)
    rd.write_json(out / rd.PLAN, plan)
    summary.update(timestep=plan["timestep"], timestep_governs=plan["timestep_governs"],
                   timestep_limits=plan["timestep_limits"])
    first = state.step
    bar, progress = pour_bar(scene.name, plan["timestep"], plan["max_steps"], first, n_fibres=scene["pour"]["count"])

    t0 = time.perf_counter()
    try:
        result = drive(state, m, plan, out, v_release, resume, progress, threads)
    finally:
        bar.close()
    wall = time.perf_counter() - t0
    summary.update(result)
    add_wall_time(summary, wall)
    summary["simulated_time"] = result["steps"] * plan["timestep"]
    summary["atom_steps_per_s"] = (result["steps"] - first) * state.n / wall if wall > 0 else float("nan")
    summary["fibre_steps_per_s"] = summary["atom_steps_per_s"] / m.n_elem
    summary["omega_limit"] = omega_limit_text(scene["run"], "on each element: the paper's rescale")
    rd.write_json(out / rd.SUMMARY, summary)
    return summary
