"""The command line as a user meets it: what init writes, --version, python -m, help on every
argument, errors that name the file or directory, warnings and totals printed at a run's end."""
import argparse
import json
import subprocess
import sys

import pytest

from fibreflow import __version__
from fibreflow.analysis.analyse import shallow_bed_warning
from fibreflow.cli import _print_warnings, _steps_and_time, build_parser, main
from fibreflow.scene import tomllib


def test_init_writes_a_pour_of_the_base_case_by_default_and_says_so(tmp_path, capsys):
    assert main(["init", str(tmp_path / "s.toml")]) == 0
    text = (tmp_path / "s.toml").read_text()
    scene = tomllib.loads(text)
    assert scene["scene"] == "pour" and scene["pour"]["count"] == 1000 and scene["fibre"]["aspect_ratio"] == 20.0
    assert text.splitlines()[0].startswith("# fibreflow scene: a pour of the paper's base case")
    assert main(["init", str(tmp_path / "b.toml"), "--scene", "bend"]) == 0
    b = (tmp_path / "b.toml").read_text()
    assert tomllib.loads(b)["scene"] == "bend" and "bending test" in b.splitlines()[0]
    assert main(["validate", str(tmp_path / "s.toml"), str(tmp_path / "b.toml")]) == 0


def test_version_and_python_dash_m(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.strip() == f"fibreflow {__version__}"
    r = subprocess.run([sys.executable, "-m", "fibreflow", "--version"], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == f"fibreflow {__version__}"


def _commands():
    p = build_parser()
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices


@pytest.mark.parametrize("name", sorted(_commands()))
def test_every_argument_has_help_and_every_command_an_example(name):
    q = _commands()[name]
    for action in q._actions:
        if not isinstance(action, argparse._HelpAction):
            assert action.help, f"fibreflow {name}: {action.dest} has no help"
    assert q.epilog and f"fibreflow {name}" in q.epilog


def test_validate_names_the_file_each_error_is_in(tmp_path, capsys):
    good, bad = tmp_path / "good.toml", tmp_path / "bad.toml"
    assert main(["init", str(good)]) == 0
    bad.write_text(good.read_text().replace("n_elem = 3", "n_elem = 2"))
    capsys.readouterr()
    assert main(["validate", str(good), str(bad)]) == 2
    out = capsys.readouterr()
    assert f"{good}: ok" in out.out
    errors = [line for line in out.err.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and str(bad) in errors[0] and "n_elem" in errors[0]


@pytest.mark.parametrize("cmd", ["analyse", "plot", "run"])
def test_a_missing_run_directory_is_named_as_such(tmp_path, capsys, cmd):
    assert main([cmd, str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err
    assert str(tmp_path / "nope") in err and "no such" in err and "Traceback" not in err
    (tmp_path / "empty").mkdir()
    assert main([cmd, str(tmp_path / "empty")]) == 2
    assert "not a run directory" in capsys.readouterr().err


def test_a_runs_warnings_are_printed_at_its_end(capsys):
    _print_warnings({"warnings": ["an overlap of 0.12 d, past its design value"],
                     "analysis_warnings": ["the bed is too shallow"],
                     "lammps_warnings": {"messages": ["Bond atoms missing"]}, "timestep_warning": "dt near its limit"})
    err = capsys.readouterr().err.splitlines()
    assert err == ["warning: dt near its limit", "LAMMPS warning: Bond atoms missing",
                   "warning: an overlap of 0.12 d, past its design value", "warning: the bed is too shallow"]


def test_after_a_resume_the_last_line_counts_every_sitting():
    one = {"steps": 1000, "wall_time_s": 12.0, "wall_time_total_s": 12.0, "sittings": 1}
    assert _steps_and_time(one) == "1000 steps in 12.0 s"
    two = {"steps": 3000, "wall_time_s": 20.0, "wall_time_total_s": 31.5, "sittings": 2, "resumed_from_step": 1200}
    assert _steps_and_time(two) == "3000 steps in 31.5 s over 2 sittings (this one 20.0 s from step 1200)"


def test_a_bed_too_shallow_for_its_sensor_cell_says_how_deep_it_must_be():
    L, R, V = 0.1, 0.105, 7.6e-6
    # the paper's cell is the middle half of the bed: under one fibre length tall below H = 2 L
    assert shallow_bed_warning(0.25, L, (0.25, 0.75), 0.3, R, V) == []
    (w,) = shallow_bed_warning(0.05, L, (0.25, 0.75), 0.3, R, V)
    assert "0.025 m tall" in w and "at least 0.2 m deep" in w
    assert f"about {0.3 * 3.141592653589793 * R * R * 0.2 / V:.0f} fibres" in w


@pytest.mark.parametrize("cmd", ["analyse", "plot", "export"])
def test_a_run_directory_in_use_is_not_read_half_written(tmp_path, capsys, cmd):
    from fibreflow.rundir import Held

    d = tmp_path / "run"
    d.mkdir()
    (d / "scene.toml").write_text("")
    with Held(d):  # a run going on in it
        assert main([cmd, str(d)]) == 2
    err = capsys.readouterr().err
    assert "a run is going on in it now" in err and f"pid {__import__('os').getpid()}" in err
