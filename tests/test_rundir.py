"""A run directory from someone else never runs code: every value read back from it is checked
before it reaches a deck, the shell or the file system."""
import json
import subprocess
import sys

import pytest

from fibreflow import rundir as rd
from fibreflow.errors import RunFileError
from fibreflow.plan.rules import PourMonitor, check_checkpoint
from fibreflow.render import DeckValueError, render, template_names
from fibreflow.scene import resolve


def pour_scene(engine="lammps"):
    return resolve({"name": "cp", "scene": "pour", "engine": engine, "fibre": {"aspect_ratio": 10.0},
                    "vessel": {"diameter": 0.21, "height": 2.0}, "pour": {"count": 10}})


def good_checkpoint(file="restart.a"):
    mon = PourMonitor({"layers": [{"n_fibres": 10}]})
    return mon.checkpoint("restart", file[len("restart.a"):], 100) | {"file": file}


HOSTILE = [
    ("a shell command after the file name", {"file": "restart.a\nshell touch pwned"}, "file ="),
    ("a path outside the run directory", {"file": "../../etc/restart.a"}, "file ="),
    ("next_file that is a path", {"next_file": "/tmp/x"}, "next_file ="),
    ("a step that is text", {"step": "100\nshell touch pwned"}, "step ="),
    ("a negative step", {"step": -5}, "step ="),
    ("a NaN-free number that is a bool", {"worst": True}, "worst ="),
    ("a warning with a terminal escape", {"warnings": ["\x1b[2J"]}, "warnings ="),
    ("an unknown counter", {"plan": {}}, "'plan' is not a known key"),
    ("an unknown extra counter", {"extra": {"shell": 1}}, "unknown key 'shell'"),
]


@pytest.mark.parametrize("why,change,fragment", HOSTILE, ids=[h[0] for h in HOSTILE])
def test_a_hostile_checkpoint_is_refused_naming_the_key(why, change, fragment):
    state = good_checkpoint() | change
    with pytest.raises(RunFileError) as e:
        check_checkpoint(state, rd.RESTART_FILES["lammps"])
    assert fragment in str(e.value) and "\x1b" not in str(e.value)


def test_the_checkpoint_fibreflow_writes_passes_its_own_check():
    for engine, names in rd.RESTART_FILES.items():
        for name in names:
            assert check_checkpoint(good_checkpoint(name), names)["file"] == name


@pytest.mark.parametrize("text", ["", "[]", "{", '{"file": NaN}', "\xff\xfe"])
def test_a_malformed_checkpoint_file_is_a_clear_error(tmp_path, text):
    s = pour_scene()
    (tmp_path / rd.SCENE).write_text(s.to_toml())
    (tmp_path / rd.CHECKPOINT).write_bytes(text.encode("latin-1"))
    with pytest.raises(RunFileError) as e:
        rd.resumable_checkpoint(tmp_path, s.to_toml(), "lammps")
    assert "checkpoint.json" in str(e.value)


@pytest.mark.parametrize("engine", ["lammps", "reference"])
def test_running_a_directory_with_an_injected_checkpoint_runs_nothing(tmp_path, engine):
    s = pour_scene(engine)
    run = tmp_path / "run"
    run.mkdir()
    (run / rd.SCENE).write_text(s.to_toml())
    restart = rd.RESTART_FILES[engine][0]
    (run / restart).write_bytes(b"not a restart file")
    (run / rd.CHECKPOINT).write_text(json.dumps(good_checkpoint(restart) | {"file": restart + "\nshell touch pwned"}))
    r = subprocess.run([sys.executable, "-m", "fibreflow.cli", "run", str(run)], cwd=tmp_path,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert "checkpoint.json" in r.stderr and "Traceback" not in r.stderr
    assert not list(tmp_path.rglob("pwned"))


def deck_contexts():
    """(template, context) of every deck fibreflow renders: bend, torsion, pour of each fibre
    model, fresh and resumed (the resume deck reads the checkpoint's restart file)."""
    from fibreflow.engines.lammps.driver import prepare

    out = []
    for raw in ({"name": "b", "scene": "bend"}, {"name": "t", "scene": "torsion"},
                {"name": "tb", "scene": "torsion", "fibre": {"flex_mode": "beam"}}):
        t, ctx, _, _ = prepare(resolve(raw))
        out.append((t, ctx))
    for fib in ({"model": "rigid"}, {"flex_mode": "joints"}, {"flex_mode": "beam"}):
        s = resolve({**pour_scene().to_dict(), "fibre": {"aspect_ratio": 10.0, **fib}})
        t, ctx, _, _ = prepare(s)
        out.append((t, ctx))
        out.append((t, {**ctx, "restart_file": "restart.a", "rigid_file": "restart.a.rigid"}))
    return out


def _strings(v, path=()):
    """(path, value) of every string inside a context value (lists and tables included)."""
    if isinstance(v, str):
        yield path, v
    elif isinstance(v, dict):
        for k, x in v.items():
            yield from _strings(x, path + (k,))
    elif isinstance(v, (list, tuple)):
        for i, x in enumerate(v):
            yield from _strings(x, path + (i,))


def _replace(v, path, new):
    if not path:
        return new
    if isinstance(v, dict):
        return {**v, path[0]: _replace(v[path[0]], path[1:], new)}
    return [(_replace(x, path[1:], new) if i == path[0] else x) for i, x in enumerate(v)]


@pytest.mark.parametrize("value", ["x\nshell touch pwned", "a & b", "${x}", 'say "hi"', "a # b"])
def test_no_string_that_could_change_a_command_reaches_any_deck(value):
    """The renderer's own guard, whatever a caller passes: in every deck fibreflow renders, every
    string that reaches the text (found with a marker) is refused when it could end, continue or
    substitute a LAMMPS command."""
    checked = 0
    for template, ctx in deck_contexts():
        for path, v in _strings(ctx):
            if _replace(ctx, path, "MARKERxyz") == ctx:
                continue
            if "MARKERxyz" not in render(template, _replace(ctx, path, "MARKERxyz")):
                continue  # not printed by this template
            with pytest.raises(DeckValueError):
                render(template, _replace(ctx, path, value))
            checked += 1
    assert checked > 30
