"""Measurements beside the bench's points (docs/bench.md, "Beside the points"): fibreflow's own costs
that the bench reports with its points, each made by its script under ``benchmarks/`` of a source
checkout on the scene of one of the bench's cases. ``cores``: one pour on 1 and 2 cores alternately
(MPI ranks on LAMMPS, threads on the reference engine) and the speed-up (benchmarks/cores.py).
``driver_overhead``: a LAMMPS pour's Python driver against one uninterrupted LAMMPS ``run`` of the
same steps on the same deck (benchmarks/driver_overhead.py). A bench file names them in
``[[beside]]`` tables; their options are typed and checked here, never passed through as text, so a
bench file runs only these scripts with these options."""
from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from .. import rundir as rd
from .peers import checkout_file, script_arg

#: inside a bench directory: beside/<name>/ holds the scene, the script's runs, report.md and result.json
BESIDE_DIR = "beside"
RESULT = "result.json"
#: the command a result was made by (scene and options): a result made by another is made again
COMMAND = "command.json"


@dataclass(frozen=True)
class Option:
    flag: str      # the script's option
    kind: type     # int or float
    low: float     # allowed range, inclusive
    high: float


@dataclass(frozen=True)
class Measure:
    name: str
    title: str
    script: str
    options: dict          # bench-file key -> Option
    engines: tuple = ("lammps", "reference")  # the engines of the cases it can take


KNOWN = {
    "cores": Measure("cores", "one core against two", "benchmarks/cores.py", {
        "count": Option("--count", int, 1, 100000), "max_time": Option("--max-time", float, 1e-3, 1e4),
        "repeats": Option("--repeats", int, 1, 20)}),
    "driver_overhead": Measure("driver_overhead", "the Python driver's overhead", "benchmarks/driver_overhead.py", {
        "count": Option("--count", int, 1, 100000), "settle": Option("--settle", float, 1e-3, 1e3),
        "repeats": Option("--repeats", int, 1, 20), "np": Option("--np", int, 1, 64)}, engines=("lammps",)),
}


def check(where: str, spec: dict, scenes: dict) -> dict:
    """A ``[[beside]]`` table checked (name, case, options; ValueError names the key and what is
    allowed); returns {name, case, options}. ``scenes``: each case label's scene."""
    name = spec.get("name")
    if name not in KNOWN:
        raise ValueError(f"{where}: name = {name!r}: allowed: " + ", ".join(map(repr, KNOWN)))
    m = KNOWN[name]
    case = spec.get("case")
    if case not in scenes:
        raise ValueError(f"{where} {name}: case = {case!r}: allowed: a case label of the file ("
                         + ", ".join(map(repr, scenes)) + ")")
    engine = scenes[case].data[""]["engine"]
    if engine not in m.engines:
        raise ValueError(f"{where} {name}: case {case!r} runs on {engine}; allowed: a case on "
                         + " or ".join(m.engines))
    opts = {}
    for k, v in spec.items():
        if k in ("name", "case"):
            continue
        o = m.options.get(k)
        if o is None:
            raise ValueError(f"{where} {name}: {k!r} is not one of its keys; known: case, name, "
                             + ", ".join(m.options))
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and (o.kind is float or isinstance(v, int))
        if not ok or not o.low <= v <= o.high:
            raise ValueError(f"{where} {name}: {k} = {v!r}: allowed: {'an integer' if o.kind is int else 'a number'} "
                             f"in [{o.low:g}, {o.high:g}]")
        opts[k] = o.kind(v)
    return {"name": name, "case": case, "options": opts}


def missing(m: Measure) -> str | None:
    """Why the bench cannot make the measurement here, or None."""
    return None if checkout_file(m.script) else f"its script {m.script} is not here (a source checkout has it)"


def measure_dir(bench_dir: Path, name: str) -> Path:
    return Path(bench_dir) / BESIDE_DIR / name


def run_measure(m: Measure, spec: dict, scene, bench_dir: Path, log=print) -> None:
    """Make the measurement on ``scene`` (the resolved scene of the case named) into
    beside/<name>/; kept when its result.json was made by the same command (scene and options)."""
    out = measure_dir(bench_dir, m.name)
    out.mkdir(parents=True, exist_ok=True)
    text = scene.to_toml()
    opts = [w for k, v in sorted(spec["options"].items()) for w in (m.options[k].flag, repr(v))]
    if m.name == "cores":
        opts += ["--engine", scene.data[""]["engine"]]
    command = {"script": m.script, "scene": text, "options": opts}
    if (out / RESULT).is_file() and (out / COMMAND).is_file() and rd.read_json(out / COMMAND) == command:
        log(f"beside {m.name}: kept ({out / RESULT})")
        return
    (out / RESULT).unlink(missing_ok=True)
    rd.atomic_write(out / rd.SCENE, text)
    script = checkout_file(m.script)
    cwd = script.parents[1]
    argv = [sys.executable, str(script), "--scene", script_arg(out / rd.SCENE, cwd), "--out", script_arg(out / "runs", cwd),
            "--report", script_arg(out / "report.md", cwd), "--json", script_arg(out / RESULT, cwd), *opts]
    log(f"beside {m.name}: {m.title}, {' '.join(opts)}; output in {out / 'log'}")
    with open(out / "log", "w") as f:
        p = subprocess.run(argv, cwd=cwd, stdout=f, stderr=subprocess.STDOUT)
    if p.returncode or not (out / RESULT).is_file():
        raise RuntimeError(f"beside {m.name}: exit {p.returncode}; see {out / 'log'}")
    rd.write_json(out / COMMAND, command)


def results(bench_dir: Path) -> dict[str, dict]:
    """The measurements made in the bench directory: name -> the script's figures (result.json)."""
    found = {}
    for name in KNOWN:
        f = measure_dir(bench_dir, name) / RESULT
        if f.is_file():
            found[name] = rd.read_json(f)
    return found
