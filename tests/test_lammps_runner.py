"""The watched LAMMPS worker (engines/lammps/runner.py): LAMMPS's own error message comes back,
and a run that does not finish in time is killed, never left hanging."""
import pytest

from fibreflow.engines.lammps.runner import EngineError, run_deck, unused_restart_fixes

LJ = """units lj
lattice fcc 0.8442
region box block 0 5 0 5 0 5
create_box 1 box
create_atoms 1 box
mass 1 1.0
pair_style lj/cut 2.5
pair_coeff * * 1.0 1.0
velocity all create 1.0 5
fix 1 all nve
"""


def test_lammps_error_message_is_raised(tmp_path):
    (tmp_path / "in.bad").write_text(LJ + "fix 2 all no_such_style\nrun 10\n")
    with pytest.raises(EngineError) as e:
        run_deck(tmp_path, "in.bad", "log.bad", timeout=60)
    assert "ERROR" in str(e.value) and "no_such_style" in str(e.value)


def test_a_run_past_its_time_is_killed(tmp_path):
    (tmp_path / "in.long").write_text(LJ + "run 100000000\n")
    with pytest.raises(EngineError) as e:
        run_deck(tmp_path, "in.long", "log.long", timeout=3)
    assert "did not finish within 3 s" in str(e.value)


def test_a_good_deck_runs(tmp_path):
    (tmp_path / "in.ok").write_text(LJ + "run 10\n")
    res = run_deck(tmp_path, "in.ok", "log.ok", timeout=60)
    assert res.returncode == 0 and (tmp_path / "log.ok").read_text().count("Loop time") == 1


def test_a_worker_that_dies_leaves_what_it_said_in_the_run_directory(tmp_path):
    """A worker that fails outside LAMMPS (here its plan is not JSON; a rank's segfault under mpiexec
    is the case met) says why on standard error: that text is kept in worker.stderr."""
    from fibreflow.engines.lammps.runner import WORKER_STDERR

    (tmp_path / "in.ok").write_text(LJ + "run 10\n")
    (tmp_path / "plan.json").write_text("{")
    with pytest.raises(EngineError) as e:
        run_deck(tmp_path, "in.ok", "log.ok", timeout=60, plan="plan.json")
    kept = (tmp_path / WORKER_STDERR).read_text()
    assert "JSONDecodeError" in kept and "JSONDecodeError" in str(e.value)
    run_deck(tmp_path, "in.ok", "log.ok", timeout=60)  # a good run leaves no new one


@pytest.mark.mpi
def test_a_rank_that_fails_alone_fails_the_run_though_mpiexec_says_0(tmp_path, monkeypatch):
    """The mpich wheel's mpiexec passes on a lone failed rank's exit code only now and then (measured:
    rank 1 of 2 exiting 3 gave mpiexec's 0 in about half of tries; a CI run lost a result.json so).
    The worker's own failure line decides: every one of several tries must fail."""
    from fibreflow.engines.lammps import runner
    from fibreflow.engines.lammps.lib import bin_dir

    script = ("import sys\nfrom fibreflow.engines.lammps.lib import new_lammps\n"
              "lmp = new_lammps(['-screen', 'none', '-log', 'none'])\nrank = lmp.extract_setting('world_rank')\n"
              "lmp.close()\nif rank == 1:\n    print('LAMMPS error: rank 1 alone failed', file=sys.stderr, flush=True)\n"
              "sys.exit(3 if rank == 1 else 0)\n")
    monkeypatch.setattr(runner, "worker_command",
                        lambda deck, log, ranks, plan=None: [str(bin_dir() / "mpiexec"), "-n", str(ranks),
                                                             runner.sys.executable, "-c", script])
    for _ in range(6):
        with pytest.raises(EngineError) as e:
            run_deck(tmp_path, "in.none", "log.none", ranks=2, timeout=120)
        assert "rank 1 alone failed" in str(e.value)


def test_a_worker_that_lammps_sees_on_fewer_ranks_than_it_was_started_on_fails(tmp_path, monkeypatch):
    """Processes mpiexec started that never joined one MPI world would each run the whole deck as
    rank 0 in the same directory. The worker compares the ranks it was started on with LAMMPS's world
    size and stops before the deck: here a single process told it is one of 2."""
    from fibreflow.engines.lammps import runner

    one_rank = runner.worker_command
    monkeypatch.setattr(runner, "worker_command", lambda deck, log, ranks, plan=None: one_rank(deck, log, 1, plan))
    (tmp_path / "in.ok").write_text(LJ + "run 10\n")
    with pytest.raises(EngineError) as e:
        run_deck(tmp_path, "in.ok", "log.ok", ranks=2, timeout=60)
    assert "started on 2 ranks but LAMMPS sees 1" in str(e.value)
    assert "Loop time" not in (tmp_path / "log.ok").read_text()  # stopped before the deck ran


def test_the_fixes_whose_restart_data_lammps_dropped_are_named(tmp_path):
    # LAMMPS 22Jul2025's words when a command initialised the system before these fixes were defined
    (tmp_path / "log.resume1.lammps").write_text(
        "delete_bonds    parked multi\nSystem init for delete_bonds ...\nResetting global fix info from restart file:\n"
        "  fix style: NEIGH_HISTORY, fix ID: NEIGH_HISTORY_GRANULAR\nUnused restart file global fix info:\n"
        "  fix style: wall/gran/region, fix ID: walls\nUnused restart file peratom fix info:\n"
        "  fix style: property/atom, fix ID: pbody\n  fix style: wall/gran/region, fix ID: walls\n"
        "Neighbor list info ...\n")
    assert unused_restart_fixes(tmp_path, "log.resume1.lammps") == ["wall/gran/region walls", "property/atom pbody"]
    (tmp_path / "ok.lammps").write_text("Resetting peratom fix info from restart file:\n  fix style: property/atom, fix ID: pelem\n")
    assert unused_restart_fixes(tmp_path, "ok.lammps") == []
    assert unused_restart_fixes(tmp_path, "missing.lammps") == []
