"""What an install holds: every subpackage of the tree is in pyproject.toml's list (a wheel holds
what the list names, nothing else), and the templates and the paper's data are package data."""
import os
from importlib.resources import files
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib

import fibreflow

ROOT = Path(__file__).parents[1]


def test_every_subpackage_is_listed_for_the_wheel():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(cfg["packages"])
    found = {"fibreflow." + ".".join(p.relative_to(ROOT / "fibreflow").parts) if p != ROOT / "fibreflow" else "fibreflow"
             for p in (ROOT / "fibreflow").rglob("*")
             if p.is_dir() and not p.is_symlink() and p.name != "__pycache__" and any(p.glob("*.*"))}
    assert found - {"fibreflow.templates"} <= listed, found - listed
    assert "fibreflow.templates" in listed and cfg["package-dir"]["fibreflow.templates"] == "templates"
    assert "fibreflow.examples" in listed and cfg["package-dir"]["fibreflow.examples"] == "runs"


def test_the_shipped_scenes_sweeps_and_bench_files_come_with_the_package(tmp_path):
    """From a wheel installed anywhere the README's scenes and the quick bench are there."""
    from fibreflow.cli import _examples_dir

    ex = _examples_dir()  # the package fibreflow.examples (a wheel's; the checkout's runs/ in an old editable install)
    names = {p.name for p in ex.iterdir()}
    assert {"pour_small.toml", "pour_small_reference.toml", "table3_flexible_l20.toml"} <= names
    sweeps = {p.name for p in (ex / "sweeps").iterdir()}
    assert {"bench_quick.toml", "bench.toml", "table4.toml", "table4_small.toml"} <= sweeps
    from fibreflow.cli import main
    from fibreflow.studies.sweep import load_sweep

    assert main(["init", str(tmp_path / "mine.toml"), "--example", "pour_small"]) == 0
    assert (tmp_path / "mine.toml").read_text() == (ex / "pour_small.toml").read_text()
    assert load_sweep(Path(str(ex / "sweeps" / "bench_quick.toml"))).runs  # its base scene beside it


def test_templates_and_the_papers_numbers_come_with_the_package():
    names = {p.name for p in files("fibreflow.templates").iterdir()}
    assert {"base.lmp.j2", "pour.lmp.j2", "pour_steps.lmp.j2", "bend.lmp.j2", "torsion.lmp.j2"} <= names
    data = files("fibreflow") / "data"
    assert (data / "langston2015_results.csv").is_file() and (data / "langston2015_parameters.csv").is_file()


def test_the_installed_package_is_the_one_tested():
    """CI runs the suite a second time against the wheel (FIBREFLOW_TEST_INSTALLED set): then the
    package must come from site-packages, not from a source tree."""
    if os.environ.get("FIBREFLOW_TEST_INSTALLED"):
        assert "site-packages" in fibreflow.__file__, fibreflow.__file__


def test_every_result_names_the_commit_that_made_it(tmp_path):
    """From a checkout the commit is git's HEAD (with +dirty when tracked files differ); from a wheel
    the one it was built from, which its version carries (setuptools-scm's +gHASH). Either way a
    run's summary.json and results.h5 name it."""
    import re
    import subprocess

    from fibreflow.provenance import commit

    got = commit()
    if os.environ.get("FIBREFLOW_TEST_INSTALLED"):
        m = re.search(r"\+g([0-9a-f]{7,40})", fibreflow.__version__)
        assert m and got == m.group(1), (fibreflow.__version__, got)
    else:
        head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True)
        if head.returncode:
            import pytest

            pytest.skip("not a git checkout")
        assert got in (head.stdout.strip(), head.stdout.strip() + "+dirty")
    import math

    import h5py

    import fibreflow as ff

    ff.run({"name": "prov", "scene": "pour", "engine": "reference", "seed": 2, "fibre": {"aspect_ratio": 10.0},
            "vessel": {"diameter": 0.21, "height": 1.0}, "pour": {"count": 6},
            "run": {"max_time": 1.0, "omega_limit_fill": 4 * math.pi, "omega_limit_settle": 4 * math.pi,
                    "allow_partial_fill": True}}, out=tmp_path / "run", quiet=True)
    import json

    assert json.loads((tmp_path / "run" / "summary.json").read_text())["versions"]["fibreflow_commit"] == got
    with h5py.File(tmp_path / "run" / "results.h5") as h5:
        assert h5.attrs["fibreflow_commit"] == got == h5.attrs["run_fibreflow_commit"]


def test_ci_installs_the_lowest_versions_pyproject_allows():
    """.ci/lowest.txt pins every dependency with a lower bound (pyproject's own and its test extra's)
    at that bound, no more and no other: CI's third pass tests the bounds users may install."""
    import re

    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    bounds = {}
    for req in cfg["dependencies"] + cfg["optional-dependencies"]["test"]:
        m = re.fullmatch(r"([A-Za-z0-9_.-]+)(\[[^\]]*\])?\s*>=\s*([0-9.]+)(;.*)?", req.strip())
        if m and not m.group(4):  # a bound for this Python (tomli's marker is for older ones)
            bounds[m.group(1).lower()] = m.group(3)
    pins = {}
    for line in (ROOT / ".ci" / "lowest.txt").read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            name, version = line.split("==")
            pins[name.lower()] = version
    assert set(pins) == set(bounds), (set(pins) ^ set(bounds))
    for name, low in bounds.items():
        norm = lambda v: tuple(int(x) for x in v.split("."))  # noqa: E731
        assert norm(pins[name]) == norm(low) + (0,) * (len(norm(pins[name])) - len(norm(low))), (name, pins[name], low)
