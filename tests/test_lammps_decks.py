"""Rendered decks: every template over a grid of scenes is read by LAMMPS (with -skiprun), the
base-case deck matches its committed reference (volatile lines masked), and no template leaves
a value undefined."""
import itertools
import os
import re
from pathlib import Path

import jinja2
import numpy as np
import pytest

from fibreflow import rundir as rd
from fibreflow.engines.lammps import decks as single
from fibreflow.engines.lammps.model import fibre_model
from fibreflow.engines.lammps.system import data_file_text, rigid_infile_text
from fibreflow.engines.lammps.lib import new_lammps
from fibreflow.render import render, template_names
from fibreflow.engines.lammps.driver import write_inputs

from .conftest import NEEDS_LAMMPS, make_scene

REF = Path(__file__).parent / "golden_decks"
VOLATILE = re.compile(r"^# fibreflow \S+:")  # the version line

pytestmark = NEEDS_LAMMPS


def mask(text: str) -> str:
    return "\n".join("# <masked>" if VOLATILE.match(l) else l for l in text.splitlines()) + "\n"


def lammps_reads(deck_dir: Path, deck: str = rd.DECK):
    lmp = new_lammps(["-log", "none", "-screen", "none", "-nocite", "-skiprun"])
    cwd = os.getcwd()
    try:
        os.chdir(deck_dir)
        lmp.file(deck)
        return lmp.get_natoms(), lmp.extract_global("nbonds")
    finally:
        os.chdir(cwd)
        lmp.close()


GRID = list(itertools.product(["rigid", "joints", "beam"], [1, 3, 5], [10, 20, 30]))


@pytest.mark.parametrize("model,n_elem,lam", GRID)
def test_pour_deck_of_every_fibre_model_is_read_by_lammps(tmp_path, model, n_elem, lam):
    fib = {"model": "rigid"} if model == "rigid" else {"flex_mode": model}
    s = make_scene(scene="pour", fibre={**fib, "n_elem": n_elem, "aspect_ratio": lam},
                   vessel={"diameter": 0.61, "height": 2.0}, pour={"count": 5})
    write_inputs(s, tmp_path)
    natoms, nbonds = lammps_reads(tmp_path)
    m = fibre_model(s)
    assert natoms == 5 * m.n_spheres
    assert nbonds == 5 * len(m.layout.bonds)


@pytest.mark.parametrize("kind,mode,n_elem,lam",
                         [(k, m, n, l) for k in ("bend", "torsion") for m in ("joints", "beam")
                          for n in (1, 3, 5) for l in (10, 20, 30) if not (m == "joints" and n == 1)])
def test_scene_decks_are_read_by_lammps(tmp_path, kind, mode, n_elem, lam):
    s = make_scene(scene=kind, fibre={"flex_mode": mode, "n_elem": n_elem, "aspect_ratio": lam})
    write_inputs(s, tmp_path)
    natoms, _ = lammps_reads(tmp_path)
    assert natoms == fibre_model(s).n_spheres


@pytest.mark.parametrize("kind", ["bend", "torsion", "pour"])
def test_no_deck_keeps_a_compute_that_would_tally_the_virial_or_energies(tmp_path, kind):
    """LAMMPS tallies the virial (and the energies) on every step on which a pressure (or potential
    energy) compute is due, and fix halt marks its next check step on every compute that tracks
    steps: with LAMMPS's default thermo_press and thermo_pe in place, each overlap check step
    tallied the virial of every rigid body's atoms. Nothing in fibreflow reads either."""
    s = make_scene(name="base_case", scene=kind, **({"pour": {"count": 5}, "vessel": {"height": 2.0}}
                                                     if kind == "pour" else {}))
    write_inputs(s, tmp_path)
    lmp = new_lammps(["-log", "none", "-screen", "none", "-nocite", "-skiprun"])
    cwd = os.getcwd()
    try:
        os.chdir(tmp_path)
        lmp.file(rd.DECK)
        ids = set(lmp.available_ids("compute"))
    finally:
        os.chdir(cwd)
        lmp.close()
    assert "ke" in ids and not ids & {"thermo_press", "thermo_pe"}, sorted(ids)


KINDS = ("bend", "torsion", "pour")


@pytest.mark.parametrize("kind", KINDS)
def test_base_case_deck_matches_reference(tmp_path, kind):
    s = make_scene(name="base_case", scene=kind)
    write_inputs(s, tmp_path)
    got = mask((tmp_path / rd.DECK).read_text())
    ref = REF / f"{kind}_base_case.lmp"
    # compared only: a deliberate template change regenerates them with the tool, never here
    assert got == ref.read_text(), (f"rendered {kind} deck differs from {ref}; if intended, "
                                    "`python -m tests.golden_decks.regenerate` and review the diff")


def test_every_value_a_deck_uses_must_be_given():
    """StrictUndefined: leaving out any one value a deck uses is an error, never a silent blank."""
    from .test_rundir import deck_contexts

    used = 0
    for template, ctx in deck_contexts():
        full = render(template, ctx)
        for key in ctx:
            rest = {k: v for k, v in ctx.items() if k != key}
            try:
                text = render(template, rest)
            except jinja2.UndefinedError:
                used += 1
                continue
            assert text == full, f"{template}: leaving out {key!r} changed the deck without an error"
    assert used > 50


def test_each_lammps_command_is_written_once():
    """A command is written in one template only: an id (fix, compute, variable, group) is defined in
    one place, and no other command line is repeated in another template. Re-making a fix after its unfix, and changing a group
    (union, subtract, delete), are not new definitions."""
    from importlib.resources import files

    seen = {}
    for name in template_names():
        text = re.sub(r"{#.*?#}", "", (files("fibreflow.templates") / name).read_text(), flags=re.S)
        unfixed = set()
        for line in text.splitlines():
            words = line.split()
            if not words or words[0].startswith(("#", "{")):
                continue
            if words[0] == "unfix":
                unfixed.add(words[1])
            if words[0] == "fix" and words[1] in unfixed:
                continue
            if words[0] == "group" and len(words) > 2 and words[2] in ("union", "subtract", "intersect", "delete"):
                continue
            if words[0] in ("fix", "compute", "variable", "unfix", "run", "group", "velocity"):
                key = " ".join(words[:2])  # an id is defined in one place
            else:  # any other command: the same line (values aside) in one place
                key = re.sub(r"{{.*?}}", "<value>", " ".join(words))
            seen.setdefault(key, set()).add(name)
    repeated = {k: v for k, v in seen.items() if len(v) > 1 and not k.startswith(("unfix", "run"))}
    assert not repeated, repeated


def test_the_lammps_engine_issues_no_command_but_variables_and_includes():
    """Every LAMMPS command is in a template: the Python that talks to LAMMPS (the worker, the
    driver, anything under engines/lammps/) only sets variables and includes rendered files."""
    import ast

    import fibreflow.engines.lammps as pkg

    calls = 0
    for path in Path(pkg.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and \
                    node.func.attr in ("command", "commands_string", "commands_list"):
                calls += 1
                assert node.func.attr == "command", f"{path.name}:{node.lineno}: {node.func.attr}"
                arg = node.args[0]
                head = arg.value if isinstance(arg, ast.Constant) else (
                    arg.values[0].value if isinstance(arg, ast.JoinedStr) and isinstance(arg.values[0], ast.Constant) else "")
                assert re.match(r"(variable \w+ (equal|string) |include )", head), \
                    f"{path.name}:{node.lineno}: a LAMMPS command outside the templates: {head!r}"
    assert calls >= 10


def test_pour_deck_defines_few_groups_whatever_the_number_of_layers(tmp_path):
    """LAMMPS allows 32 groups: layers are not groups of their own."""
    s = make_scene(scene="pour", fibre={"aspect_ratio": 10.0}, vessel={"diameter": 0.05, "height": 10.0},
                   pour={"count": 60, "pitch": 1.0, "fill": "layers"})
    from fibreflow.plan.fill import layout

    assert layout(s)["layers"] > 32
    write_inputs(s, tmp_path)
    deck = (tmp_path / rd.DECK).read_text()
    assert sum(1 for l in deck.splitlines() if l.startswith("group ")) <= 3
    lammps_reads(tmp_path)
