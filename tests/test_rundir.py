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


# ---------------------------------------------------------------- a run directory belongs to one scene
TINY = 'name = "{name}"\nscene = "pour"\nengine = "reference"\nseed = {seed}\n[fibre]\naspect_ratio = 10.0\n' \
       '[vessel]\ndiameter = 0.21\nheight = 1.0\n[pour]\ncount = 6\n[run]\nmax_time = 2.0\ncheckpoint_interval = 0.02\n'


def _run(*args, cwd):
    return subprocess.run([sys.executable, "-m", "fibreflow.cli", "run", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def test_another_scene_is_refused_and_force_replaces_it(tmp_path):
    (tmp_path / "a.toml").write_text(TINY.format(name="a", seed=1))
    (tmp_path / "b.toml").write_text(TINY.format(name="b", seed=2))
    assert _run("a.toml", "--out", "X", cwd=tmp_path).returncode == 0
    first = (tmp_path / "X" / "final.dump").read_bytes()
    r = _run("b.toml", "--out", "X", cwd=tmp_path)
    assert r.returncode == 2 and "holds a run of another scene ('a'" in r.stderr and "seed 1 -> 2" in r.stderr
    assert (tmp_path / "X" / "final.dump").read_bytes() == first, "the other run was touched"
    assert _run("b.toml", "--out", "X", "--force", cwd=tmp_path).returncode == 0
    assert (tmp_path / "X" / "final.dump").read_bytes() != first


def test_two_scenes_of_one_name_do_not_share_the_default_directory(tmp_path):
    (tmp_path / "a.toml").write_text(TINY.format(name="same", seed=1))
    (tmp_path / "b.toml").write_text(TINY.format(name="same", seed=2))
    assert _run("a.toml", cwd=tmp_path).returncode == 0
    r = _run("b.toml", cwd=tmp_path)
    assert r.returncode == 2 and "runs/out/same" in r.stderr


def test_a_folder_with_the_users_own_files_is_refused(tmp_path):
    (tmp_path / "scene.toml").write_text("# my notes\n" + TINY.format(name="mine", seed=1))
    r = _run("scene.toml", "--out", ".", cwd=tmp_path)
    assert r.returncode == 2 and "did not write" in r.stderr
    assert (tmp_path / "scene.toml").read_text().startswith("# my notes")


def test_an_edited_scene_is_refused_naming_what_changed(tmp_path):
    (tmp_path / "a.toml").write_text(TINY.format(name="a", seed=1))
    assert _run("a.toml", "--out", "X", cwd=tmp_path).returncode == 0
    sc = tmp_path / "X" / "scene.toml"
    sc.write_text(sc.read_text().replace("count = 6", "count = 8"))
    r = _run("X", cwd=tmp_path)
    assert r.returncode == 2 and "pour.count 6 -> 8" in r.stderr
    assert _run("X", "--force", cwd=tmp_path).returncode == 0
    assert json.loads((tmp_path / "X" / "summary.json").read_text())["n_fibres"] == 8


def test_out_that_is_a_file_or_a_link_is_refused(tmp_path):
    (tmp_path / "a.toml").write_text(TINY.format(name="a", seed=1))
    (tmp_path / "F").write_text("x")
    r = _run("a.toml", "--out", "F", cwd=tmp_path)
    assert r.returncode == 2 and "is a file" in r.stderr and "Traceback" not in r.stderr
    (tmp_path / "L").mkdir()
    (tmp_path / "target").write_text("precious\n")
    (tmp_path / "L" / "dump.lammpstrj").symlink_to(tmp_path / "target")
    r = _run("a.toml", "--out", "L", cwd=tmp_path)
    assert r.returncode == 2 and "symbolic link" in r.stderr
    assert (tmp_path / "target").read_text() == "precious\n"


def test_a_corrupt_restart_falls_back_to_the_previous_checkpoint(tmp_path):
    (tmp_path / "a.toml").write_text(TINY.format(name="a", seed=1))
    assert _run("a.toml", "--out", "X", cwd=tmp_path).returncode == 0
    x = tmp_path / "X"
    end = (x / "final.dump").read_bytes()
    assert (x / "checkpoint.prev.json").exists()
    # as if killed after the last checkpoint: no summary, and the newest restart file cut short
    for f in ("summary.json", "final.dump", "results.h5"):
        (x / f).unlink()
    newest = json.loads((x / "checkpoint.json").read_text())["file"]
    (x / newest).write_bytes((x / newest).read_bytes()[:100])
    r = _run("X", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "going on from the previous checkpoint" in r.stdout
    assert (x / "final.dump").read_bytes() == end  # the same end, bit for bit
    (x / "summary.json").unlink()
    for f in ("checkpoint.json", "checkpoint.prev.json"):
        state = json.loads((x / f).read_text())
        (x / state["file"]).unlink()
    r = _run("X", cwd=tmp_path)
    assert r.returncode == 2 and "no checkpoint is usable" in r.stderr


def test_result_files_are_readable_by_others(tmp_path):
    p = tmp_path / "f.json"
    rd.write_json(p, {"a": float("nan"), "b": [1.0, float("inf")]})
    assert p.stat().st_mode & 0o044 == 0o044
    data = json.loads(p.read_text())  # strict JSON: no NaN
    assert data["a"] is None and data["b"] == [1.0, None] and data["null_keys"] == ["a", "b[1]"]


def test_a_cut_or_foreign_dump_and_a_truncated_results_file_are_clear_errors(tmp_path):
    (tmp_path / "a.toml").write_text(TINY.format(name="a", seed=1))
    assert _run("a.toml", "--out", "X", cwd=tmp_path).returncode == 0
    x = tmp_path / "X"
    cli = [sys.executable, "-m", "fibreflow.cli"]
    text = (x / "dump.lammpstrj").read_text()
    (x / "dump.lammpstrj").write_text(text[: len(text) - 200])
    r = subprocess.run(cli + ["analyse", str(x)], capture_output=True, text=True)
    assert r.returncode == 2 and "cut short" in r.stderr and "Traceback" not in r.stderr
    frame = (x / "final.dump").read_text().splitlines()
    n = int(frame[3])
    (x / "final.dump").write_text("\n".join(frame[:3] + [str(n - 6)] + frame[4:4 + 5 + n - 6]) + "\n")
    r = subprocess.run(cli + ["analyse", str(x), "--last"], capture_output=True, text=True)
    assert r.returncode == 2 and f"holds {n - 6} of the run's {n}" in r.stderr
    h5 = (x / "results.h5").read_bytes()
    (x / "results.h5").write_bytes(h5[:1000])
    r = subprocess.run(cli + ["plot", str(x)], capture_output=True, text=True)
    assert r.returncode == 2 and "results.h5" in r.stderr and "Traceback" not in r.stderr


def test_a_rigid_body_file_of_another_step_is_not_resumed_from(tmp_path):
    """The newest checkpoint's restart.b.rigid is of an older step (a run before 2026-12-17 could
    leave one): the previous checkpoint, whose files are of its own step, is taken, and said so."""
    from fibreflow.rundir import resumable_checkpoint

    s = pour_scene()
    (tmp_path / "scene.toml").write_text(s.to_toml())
    for letter, step, rigid_step in (("a", 100, 100), ("b", 200, 150)):
        (tmp_path / f"restart.{letter}").write_bytes(b"LammpS RestartT" + b"\0" * 64)
        (tmp_path / f"restart.{letter}.rigid").write_text(
            f"# fix rigid mass, COM, inertia tensor info for 3 bodies on timestep {rigid_step}\n\n3\n")
    newest = good_checkpoint("restart.b") | {"step": 200}
    prev = good_checkpoint("restart.a") | {"step": 100}
    (tmp_path / "checkpoint.json").write_text(json.dumps(newest))
    (tmp_path / "checkpoint.prev.json").write_text(json.dumps(prev))
    said = []
    state = resumable_checkpoint(tmp_path, s.to_toml(), "lammps", ("", ".rigid"), log=said.append)
    assert state["file"] == "restart.a" and state["step"] == 100
    assert said and "not of its step 200" in said[0]


def test_a_directory_in_use_is_refused_naming_its_holder_and_runs_once_it_is_free(tmp_path):
    """Two runs in one directory would write the same checkpoints and dumps at once: the second is
    refused before it writes anything, naming the holder (here this test's process)."""
    import os

    (tmp_path / "a.toml").write_text(TINY.format(name="a", seed=1))
    with rd.Held(tmp_path / "X"):
        assert rd.in_use(tmp_path / "X").startswith(f"pid {os.getpid()} ")
        r = _run("a.toml", "--out", "X", cwd=tmp_path)
        assert r.returncode == 2 and "in use by another fibreflow run (pid " in r.stderr
        assert "Traceback" not in r.stderr and sorted(os.listdir(tmp_path / "X")) == [rd.LOCK]
    assert rd.in_use(tmp_path / "X") is None
    assert _run("a.toml", "--out", "X", cwd=tmp_path).returncode == 0
    assert json.loads((tmp_path / "X" / "summary.json").read_text())["status"] == "settled"


def test_the_lock_goes_with_its_process_however_it_ends(tmp_path):
    """kill -9 leaves no stale lock: the system drops an flock with its holder."""
    code = ("import sys, time; from fibreflow import rundir as rd\n"
            "with rd.Held(sys.argv[1]):\n    print('held', flush=True); time.sleep(60)\n")
    p = subprocess.Popen([sys.executable, "-c", code, str(tmp_path / "X")], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "held"
        assert rd.in_use(tmp_path / "X") is not None
        with pytest.raises(RunFileError, match="in use by another fibreflow run"):
            rd.Held(tmp_path / "X").__enter__()
    finally:
        p.kill()
        p.wait()
    with rd.Held(tmp_path / "X"):
        pass


def test_a_lock_that_is_a_link_is_refused_and_a_refused_folder_keeps_no_lock(tmp_path):
    (tmp_path / "a.toml").write_text(TINY.format(name="a", seed=1))
    (tmp_path / "L").mkdir()
    (tmp_path / "target").write_text("precious\n")
    (tmp_path / "L" / rd.LOCK).symlink_to(tmp_path / "target")
    r = _run("a.toml", "--out", "L", cwd=tmp_path)
    assert r.returncode == 2 and "run.lock: cannot be opened" in r.stderr
    assert (tmp_path / "target").read_text() == "precious\n"
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("mine\n")
    r = _run("a.toml", "--out", "mine", cwd=tmp_path)
    assert r.returncode == 2 and "did not write" in r.stderr
    assert sorted(p.name for p in (tmp_path / "mine").iterdir()) == ["notes.txt"]


def test_a_file_system_without_locks_runs_with_a_warning(tmp_path, monkeypatch, capsys):
    """Lustre mounted without flock answers ENOLCK: the run goes on (a cluster's scratch must work),
    saying that nothing stops a second run there; only a lock held elsewhere refuses."""
    import errno
    import fcntl

    def no_locks(fd, op):
        raise OSError(errno.ENOLCK, "No locks available")

    monkeypatch.setattr(fcntl, "flock", no_locks)
    with rd.Held(tmp_path / "X"):
        assert rd.in_use(tmp_path / "X") is None
    assert "cannot be locked (No locks available)" in capsys.readouterr().err
