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
