"""Rewrite the golden decks from what fibreflow renders now, after a deliberate change to a
template: `python -m tests.golden_decks.regenerate` from the checkout's top; review `git diff
tests/golden_decks` before committing. The test that compares them never writes them."""
import tempfile
from pathlib import Path

from fibreflow import rundir as rd
from fibreflow.engines.lammps.driver import write_inputs

from ..conftest import make_scene
from ..test_lammps_decks import KINDS, REF, mask


def main() -> None:
    for kind in KINDS:
        with tempfile.TemporaryDirectory() as tmp:
            write_inputs(make_scene(name="base_case", scene=kind), Path(tmp))
            text = mask((Path(tmp) / rd.DECK).read_text())
        ref = REF / f"{kind}_base_case.lmp"
        changed = not ref.exists() or ref.read_text() != text
        ref.write_text(text)
        print(f"{ref}: {'rewritten' if changed else 'unchanged'}")


if __name__ == "__main__":
    main()
