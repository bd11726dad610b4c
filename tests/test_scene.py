"""Scene validation: every bad value is refused with a message naming key, value and range."""
import subprocess
import sys

import pytest

from fibreflow.scene import SceneError, base_case_toml, load_scene, loads_scene

GOOD = 'name = "ok"\nscene = "bend"\n'

# (what is wrong, scene text, fragments the message must contain)
BAD = [
    ("missing name", 'scene = "bend"\n', ["name is missing"]),
    ("unknown top-level key", GOOD + "colour = 1\n", ["colour is not a known key"]),
    ("a sweep file given as a scene", GOOD + 'base = "x.toml"\n', ["base is not a known key", "looks like a sweep file",
                                                                  "fibreflow sweep FILE --plan"]),
    ("unknown section", GOOD + "[fibres]\nn_elem = 3\n", ["[fibres] is not a known section"]),
    ("unknown key in a section", GOOD + "[fibre]\nlength = 0.2\n", ["fibre.length is not a known key"]),
    ("wrong scene", 'name = "x"\nscene = "shake"\n', ["scene = 'shake'", "'pour', 'bend', 'torsion'"]),
    ("string for a number", GOOD + '[fibre]\ndiameter = "big"\n', ["fibre.diameter = 'big'", "expected a number"]),
    ("negative diameter", GOOD + "[fibre]\ndiameter = -0.01\n", ["fibre.diameter = -0.01", "out of range", "[1e-05, 1]"]),
    ("even n_elem", GOOD + "[fibre]\nn_elem = 4\n", ["fibre.n_elem = 4", "odd"]),
    ("float n_elem", GOOD + "[fibre]\nn_elem = 3.5\n", ["fibre.n_elem = 3.5", "integer"]),
    ("bool for a number", GOOD + "[contact]\nfriction = true\n", ["contact.friction = True", "expected a number"]),
    ("nan", GOOD + "[contact]\nfriction = nan\n", ["contact.friction = nan", "not a finite number"]),
    ("inf", GOOD + "[run]\nmax_time = inf\n", ["run.max_time = inf", "not a finite number"]),
    ("damping above 1", GOOD + "[contact]\ndamping = 1.5\n", ["contact.damping = 1.5", "[0, 0.99]"]),
    ("bad stiffness word", GOOD + '[contact]\nstiffness = "soft"\n', ["contact.stiffness = 'soft'", '"paper"']),
    ("zero stiffness", GOOD + "[contact]\nstiffness = 0.0\n", ["contact.stiffness = 0.0", "out of range"]),
    ("bad timestep word", GOOD + '[run]\ntimestep = "fast"\n', ["run.timestep = 'fast'", '"auto"']),
    ("timestep too large", GOOD + "[run]\ntimestep = 1.0\n", ["run.timestep = 1.0", "(0, 0.01]"]),
    ("spacing too small", GOOD + "[fibre]\nsphere_spacing = 0.01\n", ["fibre.sphere_spacing = 0.01", "[0.1, 1]"]),
    ("shear modulus out of range", GOOD + "[fibre]\nshear_modulus = 0.0\n", ["fibre.shear_modulus = 0.0", "[1, 1e+13]"]),
    ("name ending in a newline", 'name = "x\\n"\nscene = "bend"\n', ["name = 'x\\n'", "no value can reach LAMMPS"]),
    ("array of tables", GOOD + "[[pour]]\ncount = 3\n", ["[[pour]]", "single table"]),
    ("unknown array of tables", GOOD + "[[fibres]]\ncount = 3\n", ["[[fibres]] is not a known section"]),
    ("terminal escape in a key", GOOD + '"\\u001b[2J" = 1\n', ["\\x1b[2J is not a known key"]),
    ("command injection in name", 'name = "x\\nshell rm -rf /"\nscene = "bend"\n', ["name = ", "no value can reach LAMMPS"]),
    ("injection via name with spaces", 'name = "a b"\nscene = "bend"\n', ["only letters, digits"]),
    ("rigid fibre in bend", GOOD + '[fibre]\nmodel = "rigid"\n', ["fibre.model = 'rigid'", "flexible"]),
    ("one element in joints bend", GOOD + "[fibre]\nn_elem = 1\n", ["fibre.n_elem = 1", ">= 3"]),
    ("sphere clamp in joints mode", GOOD + '[bend]\nclamp = "first_sphere"\n', ["bend.clamp = 'first_sphere'"]),
    ("section not a table", GOOD.replace('scene = "bend"\n', 'scene = "bend"\nfibre = 3\n'), ["fibre"]),
    ("not TOML", "name = \n", ["not valid TOML"]),
    ("beam chain on the reference engine", GOOD + 'engine = "reference"\n[fibre]\nflex_mode = "beam"\n',
     ["fibre.flex_mode = 'beam'", "allowed with engine = 'reference': 'joints'"]),
    ("warn bound out of range", GOOD + "[run]\nwarn_joint_bend_deg = 200\n", ["run.warn_joint_bend_deg = 200", "(0, 180]"]),
    ("negative seed", GOOD + "seed = -4\n", ["seed = -4", "out of range"]),
    ("unknown overlap watch", GOOD + '[run]\noverlap_watch = "never"\n', ["run.overlap_watch = 'never'", "always"]),
    ("mode damping on a joints pour", 'name = "x"\n[fibre]\nmode_damping = 0.1\n',
     ["fibre.mode_damping = 0.1", "only a beam chain's pour", "pour, joints", "'auto' or 0"]),
    ("mode damping in a beam bend test", GOOD + '[fibre]\nflex_mode = "beam"\nmode_damping = 0.2\n',
     ["fibre.mode_damping = 0.2", "here: bend, beam"]),
    ("mode damping out of range", 'name = "x"\n[fibre]\nflex_mode = "beam"\nmode_damping = 1.5\n',
     ["fibre.mode_damping = 1.5", '[0, 1] or "auto"']),
]


# refused by fibreflow.run.check: rules on the fibre's derived quantities and the engine's model
BAD_PLAN = [
    ("too few spheres per element", GOOD + "[fibre]\naspect_ratio = 3.0\nn_elem = 5\nsphere_spacing = 1.0\n",
     ["fibre.sphere_spacing", "at least 2 per element"]),
]


@pytest.mark.parametrize("why,text,fragments", BAD + BAD_PLAN, ids=[b[0] for b in BAD + BAD_PLAN])
def test_bad_scene_is_refused_with_a_clear_message(why, text, fragments):
    from fibreflow.run import check

    with pytest.raises(SceneError) as e:
        check(loads_scene(text))
    msg = str(e.value)
    for frag in fragments:
        assert frag in msg, f"{why}: {frag!r} not in {msg!r}"


def test_defaults_are_the_papers_base_case():
    s = loads_scene(GOOD)
    f, c = s["fibre"], s["contact"]
    assert (f["aspect_ratio"], f["n_elem"], f["diameter"], f["density"]) == (20.0, 3, 0.01, 2700.0)
    assert (f["young_modulus"], f["shear_modulus"]) == (2.8e7, 1.0e7)
    assert (c["damping"], c["friction"], c["stiffness"]) == (0.1, 0.2, "paper")


def test_init_writes_a_valid_commented_scene_that_round_trips(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(base_case_toml("s", "torsion"))
    s = load_scene(p)
    assert s.kind == "torsion"
    assert "# " in p.read_text().splitlines()[0]
    assert loads_scene(s.to_toml()).to_dict() == s.to_dict()


def test_integers_for_floats_are_accepted():
    s = loads_scene(GOOD + "[fibre]\naspect_ratio = 10\n")
    assert s["fibre"]["aspect_ratio"] == 10.0 and isinstance(s["fibre"]["aspect_ratio"], float)


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "fibreflow.cli", *args], capture_output=True, text=True, cwd=cwd)


def test_cli_validate_bad_file_exits_nonzero_without_traceback(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text(GOOD + "[fibre]\nn_elem = 2\n")
    r = _cli("validate", str(p))
    assert r.returncode == 2
    assert "fibre.n_elem = 2" in r.stderr
    assert "Traceback" not in r.stderr


def test_cli_init_then_validate(tmp_path):
    r = _cli("init", str(tmp_path / "base.toml"))
    assert r.returncode == 0, r.stderr
    r = _cli("validate", str(tmp_path / "base.toml"))
    assert r.returncode == 0 and "ok" in r.stdout


def test_cli_missing_file(tmp_path):
    r = _cli("validate", str(tmp_path / "nope.toml"))
    assert r.returncode == 2 and "cannot read scene file" in r.stderr


def test_docs_scene_md_is_current():
    from pathlib import Path

    from fibreflow.scene import schema_markdown

    doc = Path(__file__).parents[1] / "docs" / "scene.md"
    assert doc.read_text() == schema_markdown(), "regenerate docs/scene.md from fibreflow.scene.schema_markdown()"


def test_every_shipped_scene_file_is_valid():
    from pathlib import Path

    files = sorted((Path(__file__).parents[1] / "runs").glob("*.toml"))
    assert len(files) >= 10
    for f in files:
        load_scene(f)


def test_real_fibres_with_a_small_shear_modulus_are_accepted():
    """Carbon (E 230 GPa, G 15 GPa) and flax (50 and 2.5 GPa) are transversely isotropic: E and G are
    independent."""
    for E, G in ((230e9, 15e9), (50e9, 2.5e9)):
        s = loads_scene(GOOD + f"[fibre]\nyoung_modulus = {E!r}\nshear_modulus = {G!r}\nflex_mode = \"beam\"\n")
        assert s["fibre"]["shear_modulus"] == G


def test_a_binary_scene_file_is_a_clear_error(tmp_path):
    p = tmp_path / "bin.toml"
    p.write_bytes(b"\xff\xfe\x00name")
    r = _cli("validate", str(p))
    assert r.returncode == 2 and "not a text file" in r.stderr and "Traceback" not in r.stderr


def test_validate_reports_every_file(tmp_path):
    good, bad = tmp_path / "good.toml", tmp_path / "bad.toml"
    good.write_text(GOOD)
    bad.write_text(GOOD + "[fibre]\nn_elem = 4\n")
    r = _cli("validate", str(bad), str(good))
    assert r.returncode == 2 and "good.toml: ok" in r.stdout and "fibre.n_elem = 4" in r.stderr


def test_init_refuses_a_missing_folder_and_derives_a_valid_name(tmp_path):
    r = _cli("init", str(tmp_path / "nope" / "s.toml"))
    assert r.returncode == 2 and "nope" in r.stderr and "Traceback" not in r.stderr
    p = tmp_path / "my scene (v2).toml"
    r = _cli("init", str(p))
    assert r.returncode == 0
    assert _cli("validate", str(p)).returncode == 0


def test_mode_damping_resolves_to_the_joint_damping_in_a_beam_pour_only():
    from fibreflow.scene import mode_damping

    beam = 'name = "x"\n[fibre]\nflex_mode = "beam"\njoint_damping = 0.3\n'
    assert mode_damping(loads_scene(beam)) == 0.3
    assert mode_damping(loads_scene(beam + "mode_damping = 0.05\n")) == 0.05
    assert mode_damping(loads_scene(beam + "mode_damping = 0\n")) == 0.0
    assert mode_damping(loads_scene('name = "x"\n')) == 0.0  # joints
    assert mode_damping(loads_scene(GOOD + '[fibre]\nflex_mode = "beam"\n')) == 0.0  # the bend test
