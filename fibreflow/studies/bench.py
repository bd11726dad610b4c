"""``fibreflow bench``: speed against error on one pour scene (docs/bench.md). A bench file is a sweep
file (docs/sweeps.md) whose cases are the fidelity points, each pinned to its engine, all on the
same seeds; the case labelled ``finest`` (and ``finest rigid`` for rigid fibres) is the reference
against which each point's error is taken, seed by seed. Every time is also given in units of a
fixed calibration scene timed in the sitting that ran it (``sittings.json``), so that benches made
on different days, or over several sittings, compare."""
from __future__ import annotations

import contextlib
import json
import math
import statistics
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

from .. import rundir as rd
from ..scene import omega_limits_applied
from .compare import gather
from .pool import run_dir, run_pool, write_sweep_copy
from .sweep import ci95_half, load_sweep

MEASURES = ("vf_sensor", "vf_bed", "s2")
NAMES = {"vf_sensor": "vf sensor", "vf_bed": "vf bed", "s2": "S"}
FINEST = "finest"
#: one record per sitting that ran points: when, the calibration scene's times, the runs it finished
SITTINGS = "sittings.json"


def calibrate(repeats: int = 3) -> float:
    """Median wall time (s) of a fixed small pour on the reference engine, run to a fixed end."""
    from ..run import run_scene
    from ..scene import resolve

    sc = resolve({"name": "calibration", "scene": "pour", "engine": "reference", "seed": 1,
                  "fibre": {"aspect_ratio": 10.0}, "vessel": {"diameter": 0.21, "height": 1.0},
                  "pour": {"count": 40, "fill": "layers"},
                  "run": {"max_time": 0.6, "allow_partial_fill": True}})
    times = []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as d, open(Path(d) / "log", "w") as log, \
                contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
            t0 = time.perf_counter()
            run_scene(sc, Path(d) / "run")
            times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _has_bed(summary: dict | None) -> bool:
    """A run that ended with a bed: settled, or stopped at max_time."""
    return bool(summary) and summary.get("status") in ("settled", "max_time")


def finished_runs(bench_dir: Path) -> set[str]:
    """Names of the bench's runs that have ended with a bed."""
    bench_dir = Path(bench_dir)
    if not bench_dir.is_dir():
        return set()
    return {d.name for d in bench_dir.iterdir() if d.is_dir() and _has_bed(rd.read_summary(d))}


def read_sittings(bench_dir: Path) -> list[dict]:
    path = Path(bench_dir) / SITTINGS
    return json.loads(path.read_text())["sittings"] if path.is_file() else []


def record_sitting(bench_dir: Path, started: str, before: float, after: float, runs: set[str]) -> None:
    """Append a sitting (its runs finished in it, its calibration before and after; ``after`` NaN
    when the sitting was interrupted) to sittings.json."""
    rows = read_sittings(bench_dir)
    rows.append({"started_utc": started, "ended_utc": _now(), "calibration_s": {"before": before, "after": after},
                 "runs": sorted(runs)})
    Path(bench_dir).mkdir(parents=True, exist_ok=True)
    rd.atomic_write(Path(bench_dir) / SITTINGS, json.dumps({"sittings": rows}, indent=1) + "\n")


def _now() -> str:
    return datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def sitting_units(sittings: list[dict]) -> dict[str, float]:
    """Each run's calibration time (``read_sittings``): the mean of its sitting's before and after
    (before alone when the sitting was cut short); a run finished again in a later sitting takes the
    later one."""
    units = {}
    for s in sittings:
        c = [v for v in (s["calibration_s"].get("before"), s["calibration_s"].get("after"))
             if isinstance(v, (int, float)) and math.isfinite(v)]
        if c:
            units.update(dict.fromkeys(s["runs"], statistics.mean(c)))
    return units


def finest_for(case: dict, cases: list[dict]) -> dict | None:
    """The finest point of the same fibre model (rigid or flexible) and, where the bench has one,
    the same angular-velocity limit (``limits``: the fill's and the settle's): the limit is part of
    the model a point simulates, so its error measures the fidelity (step, spheres, engine) alone."""
    model = case["ident"]["model"]
    cands = [c for c in cases if c["case"].startswith(FINEST) and c["ident"]["model"] == model]
    same = [c for c in cands if c.get("limits") == case.get("limits")]
    return (same or cands or [None])[0]


def paired_error(case: dict, ref: dict, key: str) -> tuple[float, float, int]:
    """Mean and 95% half-width of the seed-by-seed difference case - ref of ``key``; the seeds both settled."""
    common = [s for s in case["seeds"] if s in ref["seeds"]]
    d = [case["values"][key][case["seeds"].index(s)] - ref["values"][key][ref["seeds"].index(s)] for s in common]
    return (statistics.mean(d) if d else math.nan), ci95_half(d), len(d)


def _median(xs):
    xs = [x for x in xs if isinstance(x, (int, float)) and math.isfinite(x)]
    return statistics.median(xs) if xs else math.nan


def points(bench_dir: Path, unit: float = math.nan, units: dict[str, float] | None = None, sw=None) -> list[dict]:
    """One row per point: cost (medians over its finished runs) and accuracy against its finest.
    ``wall_calibrated``: the median of each run's wall time over the calibration of the sitting that
    ran it (``units``, by run name; by default from sittings.json), or over ``unit`` for a run no
    sitting recorded (``runs_calibrated_now``)."""
    bench_dir = Path(bench_dir)
    sw = sw or load_sweep(bench_dir / "sweep.toml")
    cases = gather(bench_dir)
    if units is None:
        units = sitting_units(read_sittings(bench_dir))
    for c in cases:
        # the limit as applied: a beam chain's scene may name one that acts on no body of it
        c["limits"] = omega_limits_applied(next(r.scene for r in sw.runs if r.case == c["case"]
                                                and r.engine == c["engine"]))
    rows, forms = [], {}
    for c in cases:
        pairs = [(Path(d).name, rd.read_summary(d)) for d in c["dirs"]]
        pairs = [(n, s) for n, s in pairs if _has_bed(s)]
        done = [s for _, s in pairs]
        walls = [s.get("wall_time_s") / units.get(n, unit) for n, s in pairs
                 if isinstance(s.get("wall_time_s"), (int, float))]
        scene = next(r.scene for r in sw.runs if r.case == c["case"] and r.engine == c["engine"])
        row = {"point": c["case"], "engine": c["engine"], "model": c["ident"]["model"], "runs": c["runs"],
               "settled": c["settled"], "finished": len(done), "timestep_s": _median([s.get("timestep") for s in done]),
               "wall_time_s": _median([s.get("wall_time_s") for s in done]),
               "wall_calibrated": _median(walls),
               "runs_calibrated_now": sum(n not in units for n, _ in pairs),
               "steps": _median([s.get("steps") for s in done]),
               "atom_steps_per_s": _median([s.get("atom_steps_per_s") for s in done]),
               "fibre_steps_per_s": _median([s.get("fibre_steps_per_s") for s in done]),
               "peak_memory_mb": _median([s.get("peak_memory_mb") for s in done]),
               "count": scene["pour"]["count"], "limits": list(c["limits"]), "seeds": list(c["seeds"]),
               "values": {k: list(c["values"][k]) for k in MEASURES}}
        for k in MEASURES:
            v = c["values"][k]
            row[k] = statistics.mean(v) if v else math.nan
            row[k + "_ci95"] = ci95_half(v)
            row[k + "_sd"] = statistics.stdev(v) if len(v) > 1 else math.nan
        if scene["run"]["sleep"]:
            row.update(sleep_share=_median([s.get("sleep_share") for s in done]),
                       wakes=_median([s.get("wakes") for s in done]))
        forms[c["case"]] = awake_form(scene)
        ref = finest_for(c, cases)
        row["finest"] = ref["case"] if ref else None
        for k in MEASURES:
            e, h, n = paired_error(c, ref, k) if ref else (math.nan, math.nan, 0)
            row[f"err_{k}"], row[f"err_{k}_ci95"], row["paired_seeds"] = e, h, n
        rows.append(row)
    for row in rows:
        ref = next((r for r in rows if r["point"] == row["finest"]), None)
        # within the scatter: every measure's error no larger than the finest point's run-to-run spread
        row["within_scatter"] = bool(ref and all(
            math.isfinite(row[f"err_{k}"]) and abs(row[f"err_{k}"]) <= ref[k + "_sd"] for k in MEASURES))
        # which errors the seeds resolve: the paired 95% interval excludes zero (five seeds resolve an
        # error of about the run-to-run sd; a point free of error still fails the rule above now and
        # then, its mean error being a mean of a few seeds)
        row["differs"] = [k for k in MEASURES if row is not ref and math.isfinite(row[f"err_{k}"])
                          and math.isfinite(row[f"err_{k}_ci95"]) and abs(row[f"err_{k}"]) > row[f"err_{k}_ci95"]]
    for row in rows:
        form, sleeps = forms[row["point"]]
        row["awake_twin"] = next((p for p, (f, s) in forms.items() if f == form and not s), None) if sleeps else None
    return rows


SLEEP_KEYS = ("sleep", "sleep_speed", "sleep_hold_time", "sleep_wake_force", "sleep_wake_push")


def awake_form(scene) -> tuple[str, bool]:
    """(the scene as it would run awake, without its name, seed and sleep keys; whether it sleeps):
    a sleeping point's awake twin is the point with the same awake form that does not sleep."""
    d = scene.to_dict()
    for k in ("name", "seed"):
        d.pop(k, None)
    for k in SLEEP_KEYS:
        d["run"].pop(k, None)
    return json.dumps(d, sort_keys=True), bool(scene["run"]["sleep"])


def sleep_against_awake(rows: list[dict]) -> list[dict]:
    """Each sleeping point against its awake twin (the same point with run.sleep off), seed by seed:
    the mean difference of each measure with its 95% interval, whether every one is within the twin's
    run-to-run standard deviation (the rule by which sleep may become a default, issue 37), and the
    ratio of the median times to rest (raw and in calibrations)."""
    out = []
    by = {r["point"]: r for r in rows}
    for r in rows:
        t = by.get(r.get("awake_twin"))
        if not t:
            continue
        v = {"point": r["point"], "awake": t["point"], "engine": r["engine"], "model": r["model"],
             "paired_seeds": len([s for s in r["seeds"] if s in t["seeds"]]), "sleep_share": r.get("sleep_share", math.nan),
             "wakes": r.get("wakes", math.nan),
             "time_ratio_s": r["wall_time_s"] / t["wall_time_s"] if t["wall_time_s"] else math.nan,
             "time_ratio_calibrated": r["wall_calibrated"] / t["wall_calibrated"] if t["wall_calibrated"] else math.nan}
        for k in MEASURES:
            v[f"diff_{k}"], v[f"diff_{k}_ci95"], _ = paired_error(r, t, k)  # rows keep seeds and values as cases do
        v["within_awake_scatter"] = all(math.isfinite(v[f"diff_{k}"]) and abs(v[f"diff_{k}"]) <= t[k + "_sd"]
                                        for k in MEASURES)
        out.append(v)
    return out


def _sleep_lines(twins: list[dict]) -> list[str]:
    """bench.md's section on the sleeping points against the same points awake."""
    lines = ["", "## Sleeping points against the same points awake", "",
             "Each point with `run.sleep` beside its twin without it (the same scene otherwise), seed by seed: "
             "the mean difference (sleeping − awake) ± 95%; within scatter when each is no larger than the awake "
             "point's run-to-run standard deviation; time: the ratio of the median times to rest (below 1, sleep is "
             "faster), in calibrations of each run's own sitting (in seconds in brackets).", "",
             "| point | awake twin | seeds | element-steps slept | wakes | time / awake | Δ vf sensor | Δ vf bed | ΔS | "
             "within the awake scatter |", "|---|---|---|---|---|---|---|---|---|---|"]
    for v in twins:
        lines.append(f"| {v['point']} | {v['awake']} | {v['paired_seeds']} | {_f(100 * v['sleep_share'], 1)}% | "
                     f"{_f(v['wakes'], 0)} | {_f(v['time_ratio_calibrated'], 2)} ({_f(v['time_ratio_s'], 2)}) | "
                     f"{_f(v['diff_vf_sensor'])} ± {_f(v['diff_vf_sensor_ci95'])} | "
                     f"{_f(v['diff_vf_bed'])} ± {_f(v['diff_vf_bed_ci95'])} | "
                     f"{_f(v['diff_s2'], 2)} ± {_f(v['diff_s2_ci95'], 2)} | "
                     f"{'yes' if v['within_awake_scatter'] else 'no'} |")
    return lines


def cheapest(rows: list[dict], engine: str, model: str = "flexible") -> dict | None:
    """The point of ``engine`` and fibre model with the least wall time whose error is within the scatter."""
    ok = [r for r in rows if r["engine"] == engine and r["model"] == model and r["within_scatter"]
          and math.isfinite(r["wall_time_s"])]
    return min(ok, key=lambda r: r["wall_time_s"]) if ok else None


def welch_error(values: list[float], ref: list[float]) -> tuple[float, float]:
    """Mean and 95% half-width (Welch's t) of mean(values) - mean(ref): a peer's error, its seeds
    placing fibres its own way (not paired with fibreflow's)."""
    from scipy import stats

    if not values or not ref:
        return math.nan, math.nan
    e = statistics.mean(values) - statistics.mean(ref)
    if len(values) < 2 or len(ref) < 2:
        return e, math.nan
    a, b = statistics.variance(values) / len(values), statistics.variance(ref) / len(ref)
    if a + b == 0.0:
        return e, 0.0
    dof = (a + b) ** 2 / (a * a / (len(values) - 1) + b * b / (len(ref) - 1))
    return e, float(stats.t.ppf(0.975, dof) * math.sqrt(a + b))


def peer_points(bench_dir: Path, rows: list[dict], declared: list[dict]) -> list[dict]:
    """One row per peer that has runs in the bench directory (peers/<name>/), with bench.md's columns:
    cost over its runs that ended with a bed, packing and S over those that settled, and the error
    against the finest point of its fibre model without an angular-velocity limit (no peer has one)."""
    from .peers import KNOWN, peer_runs

    out = []
    for name, runs in peer_runs(bench_dir).items():
        peer = KNOWN[name]
        settled = [(n, s) for n, s, _ in runs if s["status"] == "settled"]
        cal = [s["wall_time_s"] / c for _, s, c in runs
               if math.isfinite(c) and isinstance(s.get("wall_time_s"), (int, float))]
        row = {"point": peer.title, "engine": name, "model": peer.model,
               "case": next((p["case"] for p in declared if p["name"] == name), None),
               "runs": len(runs), "settled": len(settled), "finished": len(runs),
               # as a point's: the seeds that settled (the peer's run directories end _s<seed>)
               "seeds": [int(n.rsplit("_s", 1)[1]) if n.rsplit("_s", 1)[-1].isdigit() else None for n, _ in settled],
               "timestep_s": _median([s.get("timestep") for _, s, _ in runs]),
               "wall_time_s": _median([s.get("wall_time_s") for _, s, _ in runs]),
               "wall_calibrated": _median(cal), "runs_calibrated_now": len(runs) - len(cal),
               "steps": _median([s.get("steps") for _, s, _ in runs]),
               "atom_steps_per_s": _median([s.get("atom_steps_per_s") for _, s, _ in runs]),
               "fibre_steps_per_s": _median([s.get("fibre_steps_per_s") for _, s, _ in runs]),
               "peak_memory_mb": _median([s.get("peak_memory_mb") for _, s, _ in runs]),
               "count": _median([s.get("n_fibres") for _, s, _ in runs]), "limits": [0.0, 0.0],
               "values": {k: [s[k] for _, s in settled] for k in MEASURES}}
        for k in MEASURES:
            v = row["values"][k]
            row[k] = statistics.mean(v) if v else math.nan
            row[k + "_ci95"] = ci95_half(v)
            row[k + "_sd"] = statistics.stdev(v) if len(v) > 1 else math.nan
        refs = [r for r in rows if r["point"] == r["finest"] and r["model"] == peer.model]
        ref = next((r for r in refs if r["limits"] == [0.0, 0.0]), refs[0] if refs else None)
        row["finest"], row["paired_seeds"] = (ref["point"] if ref else None), 0
        for k in MEASURES:
            row[f"err_{k}"], row[f"err_{k}_ci95"] = welch_error(row["values"][k], ref["values"][k] if ref else [])
        row["within_scatter"] = bool(ref and settled and all(
            math.isfinite(row[f"err_{k}"]) and abs(row[f"err_{k}"]) <= ref[k + "_sd"] for k in MEASURES))
        row["differs"] = [k for k in MEASURES if math.isfinite(row[f"err_{k}"]) and math.isfinite(row[f"err_{k}_ci95"])
                          and abs(row[f"err_{k}"]) > row[f"err_{k}_ci95"]]
        out.append(row)
    return out


def against_peers(rows: list[dict], peers: list[dict]) -> list[dict]:
    """Each peer beside each fibreflow point of its fibre model: the peer's time to rest over the point's
    (above 1: fibreflow is faster), in calibrations of each run's own sitting where both have them, and
    on which measures the point's mean error is no larger than the peer's (the issue's "at equal or
    better accuracy")."""
    out = []
    for p in peers:
        for r in rows:
            if r["model"] != p["model"]:
                continue
            ratio = (p["wall_calibrated"] / r["wall_calibrated"]
                     if math.isfinite(p["wall_calibrated"]) and math.isfinite(r["wall_calibrated"]) else math.nan)
            out.append({"peer": p["point"], "point": r["point"], "engine": r["engine"], "time_ratio_calibrated": ratio,
                        "time_ratio_s": p["wall_time_s"] / r["wall_time_s"], "point_within_scatter": r["within_scatter"],
                        "peer_within_scatter": p["within_scatter"],
                        "no_larger_error": [k for k in MEASURES if math.isfinite(r[f"err_{k}"])
                                            and math.isfinite(p[f"err_{k}"]) and abs(r[f"err_{k}"]) <= abs(p[f"err_{k}"])]})
    return out


def _f(v, digits=3):
    return f"{v:.{digits}f}" if isinstance(v, (int, float)) and math.isfinite(v) else "-"


def _g(v) -> str:
    return f"{v:.3g}" if isinstance(v, (int, float)) and math.isfinite(v) else "-"


def _line(r: dict) -> str:
    """A point's (or a peer's) row of bench.md's table."""
    return (f"| {r['point']} | {r['engine']} | {r['settled']}/{r['runs']} | {_g(r['timestep_s'])} | "
            f"{_f(r['wall_time_s'], 1)} | {_f(r['wall_calibrated'], 1)} | {_f(r['steps'], 0)} | "
            f"{_g(r['atom_steps_per_s'])} | {_f(r['peak_memory_mb'], 0)} | "
            f"{_f(r['vf_sensor'])} ± {_f(r['vf_sensor_ci95'])} | {_f(r['vf_bed'])} ± {_f(r['vf_bed_ci95'])} | "
            f"{_f(r['s2'], 2)} ± {_f(r['s2_ci95'], 2)} | {r['finest'] or '-'} | "
            f"{_f(r['err_vf_sensor'])} ± {_f(r['err_vf_sensor_ci95'])} | "
            f"{_f(r['err_vf_bed'])} ± {_f(r['err_vf_bed_ci95'])} | "
            f"{_f(r['err_s2'], 2)} ± {_f(r['err_s2_ci95'], 2)} | {'yes' if r['within_scatter'] else 'no'} | "
            f"{', '.join(NAMES[k] for k in r['differs']) or '-'} |")


TABLE_HEAD = ["| point | engine | settled | step (s) | wall (s) | wall / calibration | steps | atom-steps/s | "
              "peak MB | vf sensor | vf bed | S | against | error vf sensor | error vf bed | error S | within scatter | "
              "error resolved (95%) |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]


def _peer_lines(peers: list[dict], versus: list[dict], declared: list[dict]) -> list[str]:
    """bench.md's section on the peers: their rows, the wall-time ratios beside fibreflow's points,
    and the declared peers that have no runs here and why."""
    from .peers import KNOWN, missing

    lines = ["", "## Peers", ""]
    absent = [(p, missing(KNOWN[p["name"]])) for p in declared if p["name"] not in {q["engine"] for q in peers}]
    if peers:
        lines += ["Each peer pours the scene of the point named (`[[peer]]` in the bench file; its deck under "
                  "`benchmarks/peers/`, what it cannot express in `peers/<name>/report.md`), on the bench's seeds; "
                  "its final state is analysed by fibreflow. Its seeds place fibres its own way, so its error is a "
                  "difference of means against its finest (Welch's 95% interval), not paired; packing and S are over "
                  "its runs that settled, times over all that ended.", "", *TABLE_HEAD,
                  *[_line(p) for p in peers], "",
                  "Beside fibreflow's points of the same fibre model: the peer's time to rest over the point's (above 1, "
                  "fibreflow is faster), in calibrations of each run's own sitting (in seconds in brackets), and the "
                  "measures on which the point's mean error is no larger than the peer's.", "",
                  "| peer | point | engine | peer time / point time | point within scatter | point's error no larger on |",
                  "|---|---|---|---|---|---|"]
        for v in versus:
            lines.append(f"| {v['peer']} | {v['point']} | {v['engine']} | {_f(v['time_ratio_calibrated'], 2)} "
                         f"({_f(v['time_ratio_s'], 2)}) | {'yes' if v['point_within_scatter'] else 'no'} | "
                         f"{', '.join(NAMES[k] for k in v['no_larger_error']) or 'none'} |")
        for p in peers:
            if p["settled"] < p["runs"]:
                lines += ["", f"{p['point']}: {p['runs'] - p['settled']} of its {p['runs']} runs stopped at max_time "
                             "before rest (their beds are left out of its packing and S)."]
    lines += [""] if absent else []
    for p, why in absent:
        lines.append(f"- {KNOWN[p['name']].title} (given the scene of {p['case']!r}): no runs here"
                     + (f"; {why}" if why else f"; run `fibreflow bench` without `--case`, or with `--peer {p['name']}`"))
    return lines


def _beside_lines(made: dict[str, dict], declared: list[dict]) -> list[str]:
    """bench.md's section on the measurements beside the points (studies/beside.py): each one's
    figures as its script measured them in one run, and those declared but not made here."""
    from .beside import KNOWN, missing

    lines = ["", "## Beside the points", ""]
    case = {b["name"]: b["case"] for b in declared}
    c = made.get("cores")
    if c:
        lines += [f"One core against two (`benchmarks/cores.py`, `beside/cores/report.md`), the scene of "
                  f"{case.get('cores', '?')!r}: {c['scene']}; {c['repeats']} repeat(s), 1 and 2 alternating; wall time of "
                  "`fibreflow run`.", "",
                  "| engine | cores as | median on 1 (s) | median on 2 (s) | speed-up | steps (1 / 2) | same final state |",
                  "|---|---|---|---|---|---|---|"]
        for eng, e in c["engines"].items():
            lines.append(f"| {eng} | {e['cores_as']} | {_f(e['median_1_s'], 1)} | {_f(e['median_2_s'], 1)} | "
                         f"{_f(e['speedup'], 2)}x | {e['steps'][0]} / {e['steps'][1]} | "
                         f"{'yes' if e['same_final_state'] else 'no'} |")
        lines.append("")
    o = made.get("driver_overhead")
    if o:
        lines += [f"The Python driver's overhead (`benchmarks/driver_overhead.py`, `beside/driver_overhead/report.md`), "
                  f"the scene of {case.get('driver_overhead', '?')!r} with {o['count']} fibres on {o['ranks']} rank(s): "
                  f"from the checkpoint at step {o['from_step']} (the fill over), {o['steps']} steps, driven by fibreflow "
                  f"(median {_f(o['median_driven_s'], 2)} s) against one uninterrupted LAMMPS `run` (median "
                  f"{_f(o['median_uninterrupted_s'], 2)} s), {len(o['driven_s'])} repeats alternating: "
                  f"**{100 * o['overhead']:+.1f}%**.", ""]
    for b in declared:
        if b["name"] not in made:
            why = missing(KNOWN[b["name"]])
            lines.append(f"- {KNOWN[b['name']].title} (`{b['name']}`, the scene of {b['case']!r}): not made here"
                         + (f"; {why}" if why else f"; run `fibreflow bench` without `--case`, or with `--beside {b['name']}`"))
    return lines


def report(bench_dir: Path, calib: tuple[float, float] | None, file: str) -> Path:
    """bench.md, bench.json and bench.png in the bench directory. ``calib``: this invocation's
    calibration times (before, after; after NaN for ``--report-only``); each run's own time is taken
    in units of the calibration of the sitting that ran it (sittings.json), these serving only runs
    that no sitting recorded."""
    bench_dir = Path(bench_dir)
    before, after = calib or (math.nan, math.nan)
    now = [v for v in (before, after) if math.isfinite(v)]
    unit = statistics.mean(now) if now else math.nan
    sittings = read_sittings(bench_dir)
    units = sitting_units(sittings)
    sw = load_sweep(bench_dir / "sweep.toml")
    rows = points(bench_dir, unit, units, sw)
    cal = sorted(units.values())
    unrecorded = sum(r["runs_calibrated_now"] for r in rows)
    how = (f"{len(sittings)} sitting(s) ran the points; each run's time is also given in units of the calibration "
           "scene (a fixed 40-fibre reference pour) timed in the sitting that ran it, the mean of its times before "
           f"and after the points ({_f(cal[0], 2)} to {_f(cal[-1], 2)} s here; `sittings.json`)") if cal else \
        "each run's time is also given in units of the calibration scene (a fixed 40-fibre reference pour)"
    if unrecorded:
        how += (f"; {unrecorded} run(s) that no sitting recorded are divided by the calibration timed when this "
                f"report was written ({_f(unit, 2)} s)")
    lines = [f"# fibreflow bench: {bench_dir.name}", "",
             f"`fibreflow bench {file}`; each point's runs on the same seeds; error = the seed-by-seed "
             "difference from the finest point of the same fibre model and angular-velocity limit (column `against`; the first finest of the model where none has the point's limit) (mean ± 95%); times are medians over "
             f"the point's runs; {how}.", "",
             *TABLE_HEAD]
    lines += [_line(r) for r in rows]
    lines += ["", "Within scatter: the mean errors of the sensor-cell packing, the whole bed's packing and S "
              "each no larger than its finest point's run-to-run standard deviation of that measure over its seeds. "
              "Error resolved: the measures whose seed-by-seed error has a 95% interval that excludes zero.", ""]
    for model in sorted({r["model"] for r in rows}):
        for eng in sorted({r["engine"] for r in rows if r["model"] == model}):
            best = cheapest(rows, eng, model)
            lines.append(f"- Cheapest {eng} point within the scatter ({model}): "
                         + (f"**{best['point']}**, {_f(best['wall_time_s'], 1)} s" if best else "none"))
    twins = sleep_against_awake(rows)
    if twins:
        lines += _sleep_lines(twins)
    declared = sw.peers
    peers = peer_points(bench_dir, rows, declared)
    versus = against_peers(rows, peers)
    if peers or declared:
        lines += _peer_lines(peers, versus, declared)
    from .beside import results as beside_results

    made = beside_results(bench_dir)
    if made or sw.beside:
        lines += _beside_lines(made, sw.beside)
    fig = _plot(bench_dir, rows, peers)
    lines += ["", f"![speed against error]({fig.name})"]
    rd.atomic_write(bench_dir / "bench.md", "\n".join(lines) + "\n")
    rd.atomic_write(bench_dir / "bench.json", json.dumps(
        {"calibration_s": {"before": before, "after": after}, "sittings": sittings, "points": rows,
         "peers": peers, "against_peers": versus, "sleep_against_awake": twins, "beside": made},
        indent=1, default=str) + "\n")
    return bench_dir / "bench.md"


def _plot(bench_dir: Path, rows: list[dict], peers: list[dict] = ()) -> Path:
    """Wall time against the signed sensor-cell packing error (mean ± 95%), one panel per fibre
    model, each finest point's run-to-run standard deviation shaded; a marker filled when its point is
    within the scatter of its own finest on all three measures (bench.md's rule), hollow otherwise;
    points numbered, their names listed beside, so that no label hides another."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import LogLocator, ScalarFormatter

    shown = [r for r in [*rows, *peers] if math.isfinite(r["wall_time_s"])]
    models = sorted({r["model"] for r in shown}) or ["flexible"]
    fig, axes = plt.subplots(1, len(models), figsize=(5.2 * len(models) + 2.6, 5.4), squeeze=False)
    names = []
    for ax, model in zip(axes[0], models):
        rs = [r for r in shown if r["model"] == model]
        # one band per finest point of this model (with and without the angular-velocity limit):
        # each point is judged against its own finest, named in bench.md's "against" column
        refs = [r for r in rows if r["model"] == model and r["point"] == r["finest"] and math.isfinite(r["vf_sensor_sd"])]
        for ref, shade, hatch in zip(sorted(refs, key=lambda r: -r["vf_sensor_sd"]), ("0.90", "0.80", "0.70"),
                                     ("", "//", "\\\\")):
            ax.axhspan(-ref["vf_sensor_sd"], ref["vf_sensor_sd"], facecolor=shade, edgecolor="0.6", hatch=hatch,
                       lw=0, label=f"{ref['point']}: run-to-run s.d.")
        for eng, marker, colour in (("lammps", "o", "tab:blue"), ("reference", "s", "tab:orange"),
                                    ("liggghts", "^", "tab:green"), ("yade", "D", "tab:purple")):
            # a peer none of whose runs settled has no error to place
            er = [r for r in rs if r["engine"] == eng and (eng in ("lammps", "reference") or math.isfinite(r["err_vf_sensor"]))]
            if not er:
                continue
            x = [r["wall_time_s"] for r in er]
            y = [r["err_vf_sensor"] if math.isfinite(r["err_vf_sensor"]) else 0.0 for r in er]
            h = [r["err_vf_sensor_ci95"] if math.isfinite(r["err_vf_sensor_ci95"]) else 0.0 for r in er]
            for filled in (True, False):  # filled: within the scatter of its own finest on every measure
                sel = [i for i, r in enumerate(er) if bool(r["within_scatter"]) is filled]
                if sel:
                    ax.errorbar([x[i] for i in sel], [y[i] for i in sel], yerr=[h[i] for i in sel], fmt=marker,
                                color=colour, mfc=colour if filled else "white", capsize=3,
                                label=f"{eng}, {'within' if filled else 'outside'} the scatter")
            for r, xi, yi in zip(er, x, y):
                late = r["finished"] - r["settled"]  # stopped at max_time: not yet at rest
                names.append(r["point"] + (f" ({late} of {r['finished']} not at rest)" if late else ""))
                ax.annotate(str(len(names)), (xi, yi), fontsize=8, xytext=(4, 4), textcoords="offset points")
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_xscale("log")
        ax.xaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        ax.xaxis.set_major_formatter(ScalarFormatter())
        ax.xaxis.set_minor_formatter(plt.NullFormatter())
        ax.set_title(f"{model} fibres")
        ax.set_xlabel("wall time to rest, median (s)")
        ax.set_ylabel("sensor-cell packing error against the finest")
        ax.legend(fontsize=7.5, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2)  # below: hides no point
    right = 1.0 - 2.6 / fig.get_figwidth()
    fig.text(right + 0.005, 0.5, "\n".join(f"{i:2d}  {n}" for i, n in enumerate(names, 1)), fontsize=7.5,
             va="center", ha="left", family="monospace")
    fig.tight_layout(rect=(0.0, 0.0, right, 1.0))
    path = bench_dir / "bench.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def bench(file: Path, out: Path, jobs: int = 1, ranks: int = 1, log=print, seeds: list[int] | None = None,
          run: bool = True, cases: list[str] | None = None, peers: list[str] | None = None,
          beside: list[str] | None = None) -> Path:
    """Calibrate, run every point (resumable: finished runs are kept), calibrate again, then the peers,
    report. ``seeds``, ``cases``: only these of the bench's seeds and points (case labels) now (the
    others later, into the same directory); the report covers every run that has finished.
    ``peers``: the bench file's peers to run now, those installed (None: all of them, or none when
    ``cases`` is given; [] none); ``beside``: the same for its measurements beside the points
    (studies/beside.py), made last. ``run=False``: run nothing, only calibrate and write the report
    over the runs that have finished (a bench built over several sittings)."""
    from . import beside as B
    from .peers import KNOWN, missing, run_peer
    from .sweep import SweepError, subset

    sw = load_sweep(file)
    if not any(c.startswith(FINEST) for c in sw.cases):
        raise SweepError(f"{file}: a bench file needs a case labelled {FINEST!r} (the reference of the error)")
    todo = subset(sw, None, seeds, cases)  # all of it when neither is given

    def pick(flag: str, what: str, table: str, declared: list[dict], asked: list[str] | None) -> list[dict]:
        """The declared entries asked for (None: all, or none when only some cases run now)."""
        by = {d["name"]: d for d in declared}
        bad = [a for a in asked or [] if a not in by]
        if bad:
            raise SweepError(f"{file}: {flag} {', '.join(bad)}: allowed: the bench file's {what} "
                             f"({', '.join(by) or f'it declares none: [[{table}]]'})")
        return [by[a] for a in (asked if asked is not None else ([] if cases else list(by)))]

    chosen = pick("--peer", "peers", "peer", sw.peers, peers)
    to_measure = pick("--beside", "measurements beside its points", "beside", sw.beside, beside)
    before = calibrate()
    log(f"calibration scene: {before:.2f} s")
    bench_dir = run_dir(out, sw, sw.runs[0]).parent
    if not run:
        if not (bench_dir / "sweep.toml").exists():  # the copy the first sitting's runs left
            raise SweepError(f"{bench_dir}: no bench directory to report on; run `fibreflow bench {file}` first")
        write_sweep_copy(sw, out)  # the file as given now: points or peers added since the last sitting
        return report(bench_dir, (before, math.nan), str(file))
    started, done_before, after = _now(), finished_runs(bench_dir), math.nan
    try:
        run_pool(todo, out, jobs=jobs, ranks=ranks, log=log)
        # the points' times are in units of the calibration before and after them: timed when they
        # end, not after the peers and the measurements beside (which can outlast the points, each
        # peer seed timing its own calibration)
        after = calibrate()
        log(f"calibration scene: {after:.2f} s")
        for p in chosen:  # after the points: each peer on the scene of its case, the bench's seeds
            why = missing(KNOWN[p["name"]])
            if why:
                log(f"peer {p['name']}: not run: {why}")
                continue
            run_peer(KNOWN[p["name"]], sw.scene_of(p["case"]), seeds or sw.seeds, bench_dir, jobs=jobs, log=log)
        for b in to_measure:  # last: each alone on the machine (they time 1 core against 2)
            why = B.missing(B.KNOWN[b["name"]])
            if why:
                log(f"beside {b['name']}: not made: {why}")
                continue
            B.run_measure(B.KNOWN[b["name"]], b, sw.scene_of(b["case"]), bench_dir, log=log)
    finally:  # interrupted too: the runs it finished keep this sitting's calibration
        finished = finished_runs(bench_dir) - done_before
        if finished:  # a sitting that finished no point (only peers, or cut short) times nothing of the table
            record_sitting(bench_dir, started, before, after, finished)
    return report(bench_dir, (before, after), str(file))
