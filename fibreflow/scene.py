"""Scene files: keys, defaults, validation.

A scene is a TOML file a person writes by hand (SI units). Defaults are the paper's
base case (Table 3: lambda = 20, n_elem = 3). ``load_scene`` returns a fully resolved,
validated ``Scene``; every problem raises ``SceneError`` naming the key, the value and
the allowed range, before anything is rendered. The key reference is docs/scene.md.
"""
from __future__ import annotations

import copy
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib  # type: ignore


from .errors import FibreflowError, shown
from . import variants


class SceneError(FibreflowError):
    """A scene value is missing, unknown, of the wrong type or out of range."""


NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\-]{0,63}$")
INF = math.inf


@dataclass(frozen=True)
class Key:
    """One scene key: its type, default and allowed range or choices."""

    kind: str  # "float", "int", "str", "name", "bool", "float|auto", "float|paper"
    default: Any = None
    lo: float = -INF
    hi: float = INF
    lo_open: bool = False  # lo excluded
    choices: tuple = ()
    doc: str = ""
    required: bool = False
    odd: bool = False


def _f(default, lo=-INF, hi=INF, doc="", lo_open=False, kind="float"):
    return Key(kind, default, lo, hi, lo_open, doc=doc)


# The schema: section -> key -> Key. Top-level keys live in section "".
SCHEMA: dict[str, dict[str, Key]] = {
    "": {
        "name": Key("name", None, doc="run name", required=True),
        "scene": Key("str", "pour", choices=("pour", "bend", "torsion"), doc="what is simulated"),
        "engine": Key("str", "lammps", choices=("lammps", "reference"), doc="which engine runs it"),
        "seed": Key("int", 1, 1, 2147483647, doc="random seed (placement, velocities, sample grids)"),
        "variant": Key("str", "none", choices=variants.NAMES,
                       doc="a named set of keys the paper leaves open, with the study that is its evidence "
                           "(docs/variants.md); it sets those keys, and a scene that sets one of them "
                           "otherwise is refused; none: every key as written"),
    },
    "fibre": {
        "model": Key("str", "flexible", choices=("flexible", "rigid"), doc="rigid: the whole fibre one body"),
        "flex_mode": Key("str", "joints", choices=("joints", "beam"),
                         doc="joints: rigid sub-elements and compliant joints (the paper); beam: every bond a beam segment"),
        "diameter": _f(0.01, 1e-5, 1.0, "fibre diameter d, m", lo_open=False),
        "aspect_ratio": _f(20.0, 1.0, 200.0, "lambda = L/d, L including both hemispherical ends", lo_open=True),
        "n_elem": Key("int", 3, 1, 51, odd=True, doc="sub-elements per fibre (odd)"),
        "density": _f(2700.0, 1.0, 1e5, "solid density, kg/m^3"),
        "young_modulus": _f(2.8e7, 1.0, 1e13, "E, Pa"),
        "shear_modulus": _f(1.0e7, 1.0, 1e13, "G, Pa"),
        "sphere_spacing": _f(0.5, 0.1, 1.0, "target centre spacing of the chain's spheres, in diameters"),
        "joint_damping": _f(0.1, 0.0, 1.0, "joint damping, fraction of critical"),
        "mode_damping": Key("float|auto", "auto", 0.0, 1.0,
                            doc="beam pours: a drag on each sphere's velocity relative to its fibre's rigid "
                                "motion that damps the free fibre's first bending mode at this fraction of "
                                "critical (the bonds' own dashpots leave it near 8e-4 in the base case; "
                                "docs/model.md, \"Modal damping\"); auto: joint_damping, as a joints chain's "
                                "first mode has it; 0 = off. Joints and rigid fibres and the bend and torsion "
                                "tests have no such drag"),
    },
    "contact": {
        "stiffness": Key("float|paper", "paper", 1e-6, 1e12, lo_open=True,
                         doc='N/m, or "paper": 3.37e6 s^-2 x element mass'),
        "stiffness_scale": _f(1.0, 0.0, 1e3, "multiplies the stiffness", lo_open=True),
        "damping": _f(0.1, 0.0, 0.99, "contact damping, fraction of critical"),
        "friction": _f(0.2, 0.0, 10.0, "fibre-fibre Coulomb friction"),
        "wall_friction": _f(0.2, 0.0, 10.0, "fibre-wall and fibre-floor Coulomb friction"),
    },
    "run": {
        "timestep": Key("float|auto", "auto", 0.0, 1e-2, lo_open=True, doc='s, or "auto"'),
        "timestep_safety": _f(0.5, 0.0, 1.0, "auto step = safety x min sqrt(m / sum k)", lo_open=True),
        "timestep_unchecked": Key("bool", False, doc="run a fixed run.timestep even above the stable step "
                                  "(refused otherwise, before the run)"),
        "max_time": _f(15.0, 0.0, 1e4, "simulated-time limit, s", lo_open=True),
        "max_overlap": _f(0.25, 0.0, 1.0, "stop when an overlap exceeds this fraction of d (the paper designs for 0.05 d; an end-on impact of a whole fibre reaches 0.13 d at the paper's stiffness)", lo_open=True),
        "overlap_watch": Key("str", "auto", choices=("auto", "always"),
                             doc="pour on LAMMPS: between checks the floor and wall are watched for run.max_overlap every "
                                 "2 steps and the closest sphere pair every 4; auto: the pair only while the fibres' "
                                 "kinetic energy could overlap a contact that far (docs/model.md, \"Overlap watch\"); "
                                 "always: at every 4th step (the same beds, slower)"),
        "max_bond_strain": _f(0.5, 0.0, 1.0, "stop when a bond length changes by more than this fraction (a joint's stretch stiffness is the contact stiffness: it opens as far as contacts overlap, 0.13 d = 0.26 of a d/2 bond in the base case); the reference engine's joints have no length: there, the opening of a joint over d/2", lo_open=True),
        "warn_joint_bend_deg": _f(60.0, 0.0, 180.0, "reference engine: warn (the paper's user-set bound) when a joint bends past this, deg", lo_open=True),
        "warn_joint_twist_deg": _f(60.0, 0.0, 180.0, "reference engine: warn when a joint twists past this, deg", lo_open=True),
        "thermo_interval": Key("int", 1000, 1, 10**9, doc="steps between log lines"),
        "check_interval": _f(0.01, 1e-6, 100.0, "pour: simulated time between settling and overlap checks, s"),
        "dump_interval": _f(0.5, 1e-6, 1e4, "pour: simulated time between dump frames, s"),
        "checkpoint_interval": _f(0.25, 1e-6, 1e4, "pour: simulated time between restart files, s"),
        "omega_limit_fill": _f(0.0, 0.0, 1e4, "pour: angular-velocity limit while filling, rad/s (0 = off)"),
        "omega_limit_settle": _f(0.0, 0.0, 1e4, "pour: angular-velocity limit while settling, rad/s (0 = off)"),
        "omega_limit_on": Key("str", "element", choices=("element", "fibre"),
                              doc="pour: what the angular-velocity limit slows: each element (a rigid fibre's one "
                                  "body, a flexible fibre's sub-elements each) or, on the reference engine, each "
                                  "fibre's rigid rotation about its centre of mass, its joints' bending left as it is "
                                  "(docs/reference.md, \"The angular-velocity limit\")"),
        "allow_partial_fill": Key("bool", False, doc="pour: a run that reaches max_time before every fibre is in "
                                  "ends as max_time (exit 0) instead of incomplete (exit 1)"),
        "profile": Key("bool", False, doc="pour on LAMMPS: LAMMPS prints its timing breakdown after every chunk "
                       "and summary.json sums it (lammps_sections_s); the physics is the same"),
        "sleep": Key("bool", False, doc="pour: a fibre at rest sleeps (not integrated) until awake fibres wake it: "
                     "on the reference engine a contact's change of push past run.sleep_wake_force or a strike "
                     "faster than twice run.sleep_speed (its contacts with other sleepers skipped, "
                     "docs/reference.md); on LAMMPS, "
                     "with a stream or a column, a change of push past run.sleep_wake_push "
                     "(docs/model.md, \"Sleeping fibres\")"),
        "sleep_speed": _f(0.005, 0.0, 10.0, "run.sleep: a fibre is quiet while its fastest point moves slower than "
                          "this, m/s", lo_open=True),
        "sleep_hold_time": _f(0.05, 0.0, 100.0, "run.sleep: a fibre sleeps once it, and every awake fibre it "
                              "touches, has been quiet this long (at the checks), s"),
        "sleep_wake_force": _f(0.3, 0.0, 1e6, "run.sleep on the reference engine: a contact on a sleeping fibre "
                               "whose force departs by more than this many of the fibre's weights from the one it "
                               "carried when both its fibres were last awake (a new contact: from none) wakes it "
                               "(0.3: a fibre dropped on a bed long asleep moves as many fibres as awake, 3 or more "
                               "about 0.6 as many; docs/reference.md, \"Sleeping fibres\")", lo_open=True),
        "sleep_wake_push": _f(0.3, 0.0, 1e6, "run.sleep on LAMMPS: a sleeping sphere whose force departs from the one "
                              "it carried when it fell asleep by more than this many of the fibre's weights wakes "
                              "its fibre (0.3: a fibre dropped on a bed long asleep moves as many fibres as awake, "
                              "1 about half as many; docs/model.md, \"Sleeping fibres\")", lo_open=True),
    },
    "vessel": {
        "diameter": _f(0.41, 1e-4, 100.0, "inner diameter of the cylindrical vessel, m"),
        "height": _f(10.0, 1e-4, 1000.0, "height of the vessel wall, m (open top)"),
    },
    "pour": {
        "count": Key("int", 1000, 1, 10**6, doc="number of fibres poured"),
        "fill": Key("str", "stream", choices=("stream", "column", "layers"),
                    doc="stream: fibres arrive one by one at arrival_rate, each let go drop_height above the bed "
                        "under it; column: the paper's column, all falling from the start, entering the simulation "
                        "on their ballistic paths; layers: a layer at a time, each when the last has landed "
                        "(docs/model.md, \"Pouring\")"),
        "arrival_rate": _f(1000.0, 0.0, 1e6, "stream: fibres arriving per second per m^2 of the vessel's "
                           "cross-section", lo_open=True),
        "late_count": Key("int", 0, 0, 10**6,
                          doc="stream: the last this many fibres arrive late, pour.late_delay after the stream "
                              "would have brought them (a fibre dropped onto a bed long at rest: the hard case of "
                              "run.sleep); 0 = none"),
        "late_delay": _f(0.0, 0.0, 1e4, "stream: how much later than the stream's rate the last pour.late_count "
                         "fibres arrive, s"),
        "pattern": Key("str", "random", choices=("random", "hex"),
                       doc="stream: where the fibres arrive: anywhere in the cross-section, or on the sites of a "
                           "hexagonal grid of pour.pitch visited in a random order each round"),
        "initial_speed": _f(0.40, 0.0, 100.0, "downward initial speed, m/s"),
        "horizontal_speed": _f(0.02, 0.0, 100.0, "spread of the random horizontal velocity component, m/s"),
        "pitch": _f(0.25, 0.0, 100.0, "least horizontal centre spacing of the falling fibres, in fibre lengths"),
        "drop_height": _f(0.2, 0.0, 1000.0, "layers and stream: height of the fibre's lowest point above the bed "
                          "under it when it is let go; column: above the floor, of the lowest level; in fibre lengths"),
        "column_spacing": _f(0.05, 0.0, 1000.0, "column: vertical distance between one fibre of the column and the "
                             "next, in fibre lengths (the fibres take the sites of a hexagonal grid in turn)",
                             lo_open=True),
        "entry_gap": _f(1.0, 0.0, 100.0, "column: a falling fibre enters the simulation this many diameters (plus "
                        "what the fastest fibre can move in a check) above the highest fibre under it", lo_open=True),
        "ballistic": Key("bool", True, doc="column: a fibre in free flight waits outside the simulation on its exact "
                         "path until it nears the bed; false: every fibre is integrated from the start"),
        "release_fraction": _f(0.1, 0.0, 1.0, "layers: the next layer is released when the kinetic energy per "
                               "released fibre is below this fraction of a fibre's energy at impact", lo_open=True),
        "tilt_deg": Key("float|auto", "auto", 0.0, 90.0,
                        doc="largest tilt of a fibre from vertical, degrees (stream and column: directions uniform "
                            "over the cone, 90 = every direction; layers: at most 30); auto: 90 for a stream (the "
                            "paper's fibres reach the bed in a fairly random orientation), 5 for a column and layers "
                            "(the paper's fibres start vertical)"),
    },
    "settle": {
        "ke_per_fibre": _f(1e-7, 0.0, 1e3, "kinetic energy per fibre below which the bed is at rest, J",
                           lo_open=True),
        "max_speed": _f(0.01, 0.0, 100.0, "largest sphere speed below which the bed is at rest, m/s", lo_open=True),
        "quiet_ke_per_fibre": _f(1e-9, 0.0, 1e3, "kinetic energy per fibre below which the bed is at rest "
                                 "whatever its fastest point (one rocking pair of near-parallel fibres in a bed "
                                 "otherwise still); 0 = off, J"),
        "hold_time": _f(0.1, 0.0, 100.0, "the bounds must hold this long, s"),
    },
    "analysis": {
        "cell_radius_fraction": _f(0.5, 0.0, 1.0, "sensor cell radius over the vessel radius", lo_open=True),
        "cell_z_fractions": Key("pair", [0.25, 0.75], 0.0, 1.0,
                                doc="sensor cell from z = a H to z = b H, H the bed height ([0.25, 0.75]: the paper's cell; "
                                    "[0.125, 0.875] makes it 1.5 times as tall, [0, 1] doubles it)"),
        "grid_spacing": _f(0.01, 1e-4, 1.0, "sample point spacing, in fibre lengths (the paper: about 0.01)"),
        "grids": Key("int", 5, 2, 100, doc="jittered sample grids; their scatter gives the uncertainty"),
        "profile_bins": Key("int", 20, 2, 1000, doc="bins of the vertical and radial packing profiles"),
        "contact_gap": _f(0.02, 0.0, 1.0, "spheres of two fibres closer than (1 + this) d are in contact"),
    },
    "bend": {
        "gravity_scale": _f(1.0, 0.0, 100.0, "gravity as a multiple of 9.81 m/s^2", lo_open=True),
        "clamp": Key("str", "auto", choices=("auto", "first_sphere", "first_element"),
                     doc="auto: first element (joints) or first sphere (beam)"),
        "periods": _f(3.0, 1.0, 100.0, "undamped oscillation periods recorded"),
        "settle_periods": _f(30.0, 1.0, 1000.0, "damped periods allowed to reach the static state"),
        "settle_damping": _f(0.5, 0.0, 5.0, "extra damping of the static phase, fraction of critical of mode 1",
                             lo_open=True),
    },
    "torsion": {
        "twist_angle": _f(0.05, -3.0, 3.0, "prescribed twist of the far end, rad"),
        "clamp": Key("str", "auto", choices=("auto", "first_sphere", "first_element"),
                     doc="auto: first element (joints) or first sphere (beam)"),
        "ramp_periods": _f(10.0, 1.0, 1000.0, "periods over which the twist is applied"),
        "periods": _f(3.0, 1.0, 100.0, "free oscillation periods recorded"),
        "settle_periods": _f(30.0, 1.0, 1000.0, "damped periods allowed to reach the static state"),
        "settle_damping": _f(0.5, 0.0, 5.0, "extra damping of the static phase, fraction of critical",
                             lo_open=True),
    },
}


def _range_text(k: Key) -> str:
    if k.kind == "name":
        return "1-64 of letters, digits, '_', '.', '-'"
    if k.kind == "bool":
        return "true or false"
    if k.kind == "pair":
        return f"two numbers a < b in [{k.lo:g}, {k.hi:g}]"
    if k.choices:
        return "one of " + ", ".join(repr(c) for c in k.choices)
    lo = "(" if k.lo_open else "["
    parts = f"{lo}{k.lo:g}, {k.hi:g}]"
    extra = []
    if k.kind == "float|auto":
        extra.append('or "auto"')
    if k.kind == "float|paper":
        extra.append('or "paper"')
    if k.odd:
        extra.append("odd")
    what = "an integer in " if k.kind == "int" else "a number in "
    return what + parts + ("" if not extra else " " + " ".join(extra))


def _where(section: str, key: str) -> str:
    return f"{section}.{key}" if section else key


def _check_value(section: str, name: str, k: Key, value: Any) -> Any:
    where = _where(section, name)

    def bad(why: str) -> SceneError:
        return SceneError(f"{where} = {value!r}: {why}; allowed: {_range_text(k)}")

    if k.kind in ("str", "name"):
        if not isinstance(value, str):
            raise bad(f"expected a string, got {type(value).__name__}")
        if k.kind == "name" and not NAME_RE.fullmatch(value):
            raise SceneError(
                f"{where} = {value!r}: only letters, digits, '_', '.', '-' (1-64 characters, "
                "starting with a letter or digit) are allowed, so that no value can reach LAMMPS as a command"
            )
        if k.choices and value not in k.choices:
            raise bad("not a known choice")
        return value
    if k.kind == "bool":
        if not isinstance(value, bool):
            raise bad(f"expected true or false, got {type(value).__name__}")
        return value
    if k.kind == "pair":
        if (not isinstance(value, list) or len(value) != 2
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value)):
            raise bad("expected a list of two numbers")
        a, b = float(value[0]), float(value[1])
        if not (math.isfinite(a) and math.isfinite(b)) or not (k.lo <= a < b <= k.hi):
            raise bad("out of range or not increasing")
        return [a, b]
    if isinstance(value, str):
        word = {"float|auto": "auto", "float|paper": "paper"}.get(k.kind)
        if word and value == word:
            return value
        raise bad("expected a number" + (f' or "{word}"' if word else ""))
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise bad(f"expected a number, got {type(value).__name__}")
    if k.kind == "int":
        if isinstance(value, float):
            if not value.is_integer():
                raise bad("expected an integer")
            value = int(value)
    else:
        value = float(value)
    if not math.isfinite(value):
        raise bad("not a finite number")
    if value < k.lo or value > k.hi or (k.lo_open and value == k.lo):
        raise bad("out of range")
    if k.odd and value % 2 == 0:
        raise bad("must be odd (the paper's central element)")
    return value


@dataclass
class Scene:
    """A validated scene: ``data[section][key]``; top-level keys in ``data[""]``."""

    data: dict = field(default_factory=dict)
    source: str | None = None

    def __getitem__(self, section: str) -> dict:
        return self.data[section]

    @property
    def name(self) -> str:
        return self.data[""]["name"]

    @property
    def kind(self) -> str:
        return self.data[""]["scene"]

    def to_dict(self) -> dict:
        """The resolved scene in the file's own shape (top-level keys at the top)."""
        out = dict(self.data[""])
        for sec, vals in self.data.items():
            if sec:
                out[sec] = dict(vals)
        return out

    def to_toml(self) -> str:
        return dumps_toml(self.to_dict())


# Each engine's wake rule has its own key (OWN_WAKE_KEY); a resolved scene records the other's
# too. One written when that key had another default records that value, which never acted: it
# reads as the default of now, so a kept run's scene still loads and is still the same scene.
OWN_WAKE_KEY = {"reference": "sleep_wake_force", "lammps": "sleep_wake_push"}
FORMER_DEFAULTS = {"sleep_wake_force": (50.0,), "sleep_wake_push": (1.0,)}


def _other_wake_key(engine: str) -> str | None:
    """The wake key of the engine that is not ``engine`` (None for an engine without sleep)."""
    return next((k for e, k in OWN_WAKE_KEY.items() if e != engine), None) if engine in OWN_WAKE_KEY else None


def resolve(raw: dict, source: str | None = None) -> Scene:
    """Validate ``raw`` (the parsed TOML) against the schema and fill in defaults."""
    if not isinstance(raw, dict):
        raise SceneError("a scene must be a table of keys")
    raw = variants.apply(raw)
    data: dict[str, dict] = {}
    for section, keys in SCHEMA.items():
        given = raw if section == "" else raw.get(section, {})
        if section and isinstance(given, list) and all(isinstance(g, dict) for g in given):
            raise SceneError(f"[[{section}]]: [{section}] is a single table; allowed: one [{section}] section, "
                             f"not an array of tables")
        if section and not isinstance(given, dict):
            raise SceneError(f"[{section}] must be a table, got {type(given).__name__}")
        out = {}
        for name, k in keys.items():
            if name in given:
                out[name] = _check_value(section, name, k, given[name])
            elif k.required:
                raise SceneError(f"{_where(section, name)} is missing; allowed: {k.doc}")
            else:
                out[name] = copy.deepcopy(k.default)
        for name in given:
            if section == "" and (isinstance(given[name], dict) or name in SCHEMA and name != ""):
                if name not in SCHEMA:
                    raise SceneError(f"[{shown(name)}] is not a known section; known: "
                                     + ", ".join(f"[{s}]" for s in SCHEMA if s))
                continue
            if section == "" and isinstance(given[name], list) and given[name] and all(
                    isinstance(g, dict) for g in given[name]):
                raise SceneError(f"[[{shown(name)}]] is not a known section; known: "
                                 + ", ".join(f"[{s}]" for s in SCHEMA if s))
            if name not in keys:
                # a sweep file given where a scene is expected: say what it is and where it goes
                hint = ("; this looks like a sweep file (it has base =): `fibreflow sweep FILE --plan` checks it, "
                        "`fibreflow sweep FILE` runs it") if section == "" and name == "base" else ""
                raise SceneError(f"{_where(section, shown(name))} is not a known key; known keys of "
                                 f"{'the top level' if not section else '[' + section + ']'}: "
                                 + ", ".join(keys) + hint)
        data[section] = out
    other = _other_wake_key(data[""].get("engine"))
    if other and data["run"][other] in FORMER_DEFAULTS[other]:
        data["run"][other] = SCHEMA["run"][other].default
    scene = Scene(data, source)
    check_consistency(scene)
    return scene


def check_consistency(s: Scene) -> None:
    """Checks that involve several keys. What needs the fibre's derived quantities (the pour fits
    the vessel, the engine can build its model) is checked by fibreflow.run.check."""
    f = s["fibre"]
    if s.kind in ("bend", "torsion"):
        sec = s[s.kind]
        if f["model"] == "rigid":
            raise SceneError(f"fibre.model = 'rigid': the {s.kind} test needs a flexible fibre; allowed: 'flexible'")
        joints = f["flex_mode"] == "joints"
        clamp = sec["clamp"]
        if joints and clamp == "first_sphere":
            raise SceneError(f"{s.kind}.clamp = 'first_sphere': in joints mode the clamp is the first element; "
                             "allowed: 'auto', 'first_element'")
        if joints and f["n_elem"] < 3:
            raise SceneError(f"fibre.n_elem = {f['n_elem']}: the {s.kind} test in joints mode needs at least "
                             "two joints; allowed: odd n_elem >= 3")
    if s.data[""]["engine"] == "reference" and beam_chain(f):
        raise SceneError("fibre.flex_mode = 'beam': the reference engine models a flexible fibre as jointed "
                         "spherocylinders (the paper's Section 2.4); allowed with engine = 'reference': 'joints'")
    md = f["mode_damping"]
    if md != "auto" and md > 0 and not (s.kind == "pour" and beam_chain(f)):
        raise SceneError(f"fibre.mode_damping = {md!r}: only a beam chain's pour has this drag (here: "
                         f"{s.kind}, {f['model'] if f['model'] == 'rigid' else f['flex_mode']}); allowed here: 'auto' or 0")
    if s["run"]["omega_limit_on"] == "fibre" and s.data[""]["engine"] != "reference":
        raise SceneError("run.omega_limit_on = 'fibre': only the reference engine limits a whole fibre's rotation "
                         "(LAMMPS limits each rigid body, an element); allowed with engine = 'lammps': 'element'")
    if s["run"]["sleep"] and s.kind != "pour":
        raise SceneError(f"run.sleep = true: fibres sleep only in a pour (here: a {s.kind} test); allowed here: false")
    if s["run"]["sleep"] and s.data[""]["engine"] == "lammps" and s["pour"]["fill"] == "layers":
        raise SceneError("run.sleep = true on the LAMMPS engine needs fibres that enter one by one (pour.fill "
                         "'stream' or 'column'; here: 'layers'); or use the reference engine")
    # each engine's wake rule has its own key: the other's is refused when set
    engine, key = s.data[""]["engine"], _other_wake_key(s.data[""]["engine"])
    if s["run"]["sleep"] and key and s["run"][key] != SCHEMA["run"][key].default:
        raise SceneError(f"run.{key} = {s['run'][key]!r}: the {engine} engine wakes a sleeping fibre on "
                         f"run.{OWN_WAKE_KEY[engine]} (docs/reference.md and docs/model.md, \"Sleeping fibres\"); "
                         f"allowed with engine = '{engine}': {SCHEMA['run'][key].default!r}")
    p = s["pour"]
    if s.kind == "pour" and (p["late_count"] or p["late_delay"]):
        if p["fill"] != "stream":
            raise SceneError(f"pour.late_count = {p['late_count']!r}: only a stream has fibres arriving late (here: "
                             f"pour.fill = {p['fill']!r}); allowed here: 0")
        if not (0 < p["late_count"] < p["count"]):
            raise SceneError(f"pour.late_count = {p['late_count']!r}: with pour.late_delay = {p['late_delay']!r} "
                             f"the late fibres must be some but not all of the pour's; allowed: 1 to "
                             f"{p['count'] - 1} (pour.count - 1), or late_delay = 0 and late_count = 0")
        if p["late_delay"] <= 0:
            raise SceneError(f"pour.late_delay = {p['late_delay']!r}: pour.late_count = {p['late_count']} fibres "
                             "arrive late only after a delay; allowed: > 0 s, or late_count = 0")
    if s.kind == "pour" and p["fill"] == "layers" and tilt_deg(p) > 30.0:
        raise SceneError(f"pour.tilt_deg = {p['tilt_deg']!r}: a layer of fibres tilted more than 30 degrees does not "
                         "fit its hexagonal grid; allowed with fill = 'layers': [0, 30]")


def same_but_newer_keys(old: dict, scene: "Scene") -> bool:
    """Whether ``old`` (a resolved scene as an earlier fibreflow wrote it) is ``scene`` but for keys
    added since, which ``scene`` holds at their defaults: the same run, written before those keys
    existed (each new key's default keeps the behaviour there was before it)."""
    if not isinstance(old, dict):
        return False
    try:
        return resolve(copy.deepcopy(old)).to_dict() == scene.to_dict()
    except (SceneError, TypeError, ValueError):
        return False


def beam_chain(fibre: dict) -> bool:
    """Whether a [fibre] section is a beam chain: flexible, every sphere bonded, no rigid element."""
    return fibre["model"] == "flexible" and fibre["flex_mode"] == "beam"


def mode_damping(s: Scene) -> float:
    """fibre.mode_damping resolved: the fraction of critical at which a beam pour's drag on the fibres'
    deformation damps their first free bending mode; 0 where there is no such drag."""
    f = s["fibre"]
    if not (s.kind == "pour" and beam_chain(f)):
        return 0.0
    md = f["mode_damping"]
    return float(f["joint_damping"] if md == "auto" else md)


def omega_limits_applied(s: Scene) -> tuple[float, float]:
    """(fill, settle) angular-velocity limits as the engines apply them, rad/s (0 = none): the limit
    acts on rigid bodies, fibres or elements, so a beam chain, which has none, runs without it."""
    r = s["run"]
    if beam_chain(s["fibre"]):
        return 0.0, 0.0
    return float(r["omega_limit_fill"]), float(r["omega_limit_settle"])


def tilt_deg(pour: dict) -> float:
    """pour.tilt_deg with "auto" resolved: 90 (every direction) for a stream, 5 for a column or layers."""
    t = pour["tilt_deg"]
    if t == "auto":
        return 90.0 if pour["fill"] == "stream" else 5.0
    return float(t)


MAX_FILE_BYTES = 1 << 20  # a scene or sweep file is a page of text; /dev/zero is not one


def read_text_file(path: Path, what: str) -> str:
    """A small UTF-8 text file, or a SceneError naming it: missing, not a regular file (a device, a
    fifo), larger than MAX_FILE_BYTES, or not text."""
    import os
    import stat

    try:
        st = os.stat(path)
        if not stat.S_ISREG(st.st_mode):
            raise SceneError(f"{path}: not a regular file; allowed: a TOML {what} file")
        if st.st_size > MAX_FILE_BYTES:
            raise SceneError(f"{path}: {st.st_size} bytes; allowed: a TOML {what} file of at most "
                             f"{MAX_FILE_BYTES} bytes")
        with open(path, "rb") as f:
            data = f.read(MAX_FILE_BYTES + 1)
    except OSError as e:
        raise SceneError(f"cannot read {what} file {path}: {e.strerror}") from None
    if len(data) > MAX_FILE_BYTES:
        raise SceneError(f"{path}: larger than {MAX_FILE_BYTES} bytes; allowed: a TOML {what} file")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise SceneError(f"{path}: not a text file (not UTF-8); allowed: a TOML {what} file") from None


def parse_toml(text: str, where: str) -> dict:
    """TOML, or a SceneError naming ``where``: invalid, or nested too deeply to read."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"{where}not valid TOML: {e}") from None
    except RecursionError:
        raise SceneError(f"{where}nested too deeply to read; allowed: the tables of docs/scene.md") from None


def load_scene(path: str | Path) -> Scene:
    path = Path(path)
    raw = parse_toml(read_text_file(path, "scene"), f"{path}: ")
    try:
        return resolve(raw, str(path))
    except RecursionError:
        raise SceneError(f"{path}: nested too deeply to read; allowed: the tables of docs/scene.md") from None


def loads_scene(text: str) -> Scene:
    return resolve(parse_toml(text, ""))


# ---------------------------------------------------------------- writing
def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def dumps_toml(d: dict, comments: bool = False) -> str:
    lines = []
    for k, v in d.items():
        if not isinstance(v, dict):
            lines.append(_line("", k, v, comments))
    for sec, vals in d.items():
        if isinstance(vals, dict):
            lines.append(f"\n[{sec}]")
            for k, v in vals.items():
                lines.append(_line(sec, k, v, comments))
    return "\n".join(lines) + "\n"


def _line(section: str, key: str, value: Any, comments: bool) -> str:
    s = f"{key} = {_toml_value(value)}"
    if comments and section in SCHEMA and key in SCHEMA[section]:
        k = SCHEMA[section][key]
        note = k.doc or ""
        s = f"{s:<32} # {note}{'; ' if note else ''}{_range_text(k)}"
    return s


# the sections a scene of each kind uses (others are allowed, and ignored)
SECTIONS_OF = {
    "pour": ("", "fibre", "contact", "vessel", "pour", "settle", "run", "analysis"),
    "bend": ("", "fibre", "contact", "run", "bend"),
    "torsion": ("", "fibre", "contact", "run", "torsion"),
}


HEADS = {"pour": "a pour of the paper's base case (Langston et al. 2015, Table 3: 1000 flexible fibres of\n"
                 "# aspect ratio 20 and 3 elements into a 0.41 m vessel)",
         "bend": "the single-fibre bending test (the paper's Fig. 2) on the base case's fibre",
         "torsion": "the single-fibre torsion test (the paper's Fig. 3) on the base case's fibre"}


def base_case_toml(name: str = "base_case", scene: str = "pour") -> str:
    """A commented scene with every key its kind uses at its default (the paper's base case)."""
    d: dict[str, Any] = {}
    for section, keys in SCHEMA.items():
        if section not in SECTIONS_OF[scene]:
            continue
        vals = {k: key.default for k, key in keys.items()}
        if section == "":
            vals["name"] = name
            vals["scene"] = scene
            d.update(vals)
        else:
            d[section] = vals
    head = (f"# fibreflow scene: {HEADS[scene]}.\n"
            "# SI units. Each line says what the key means and the values allowed.\n")
    return head + dumps_toml(d, comments=True)


def schema_markdown() -> str:
    """The scene-key reference (docs/scene.md is this text; a test keeps them equal)."""
    out = ["# Scene keys", "",
           "A scene is a TOML file, SI units. Every key but `name` has a default: the paper's base case",
           "(Langston et al. 2015, Table 3). `fibreflow init` writes them all with comments;",
           "`fibreflow validate FILE` checks a file. Generated from `fibreflow/scene.py` (`schema_markdown`).", ""]
    for section, keys in SCHEMA.items():
        out.append(f"## {'top level' if not section else '[' + section + ']'}")
        out.append("")
        out.append("| key | default | allowed | meaning |")
        out.append("|---|---|---|---|")
        for name, k in keys.items():
            default = "(required)" if k.required else f"`{_toml_value(k.default)}`"
            out.append(f"| `{name}` | {default} | {_range_text(k)} | {k.doc} |")
        out.append("")
    out += ["## Rules across keys", "",
            "- E and G are independent (fibres are transversely isotropic: carbon E 230 GPa with G 15-25 GPa):",
            "  G enters the torsion joints, and in `beam` mode Cowper's shear factor 6(1+v)/(7+6v) with",
            "  v = E/2G - 1, an isotropic formula (finite for any positive E and G).",
            "- `joints` mode needs at least 2 spheres per element (`sphere_spacing` small enough).",
            "- A pour's `analysis.grid_spacing` must leave its largest sampling grid within half of the machine's",
            "  memory, estimated from the bed's expected height (Parkhouse-Kelly packing; `analysis/budget.py`):",
            "  checked before the pour runs, the message giving the estimate and the finest spacing allowed.",
            "- `bend` and `torsion` need a flexible fibre; in `joints` mode n_elem >= 3 and the clamp is the first element.",
            "- String values are choices from a fixed list, or (`name`) letters, digits, `_ . -` only: no value can",
            "  carry a LAMMPS command into a deck.", ""]
    return "\n".join(out)
