"""The pour's rules at each check, the same for both engines: the stops, the overlap warning, when
the next layer is released, when the fill ends, when the bed is at rest, and what a checkpoint
keeps. An engine's driver measures, asks ``PourMonitor`` and acts (docs/model.md, "Pouring")."""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, fields

from .. import mechanics as mech
from ..errors import RunFileError, shown

# The closest-pair watch between checks (LAMMPS, run.overlap_watch = "auto"; docs/model.md, "Overlap
# watch"): a contact's spring can only reach run.max_overlap if the energy that meets in it reaches
# its 1/2 k (max_overlap d)^2. What meets there is bounded by the kinetic energies of the fibres
# involved and what gravity adds to them before the next check: the largest WATCH_FIBRES of them (two
# in the contact, others pushing), taken WATCH_SAFETY times over
WATCH_FIBRES = 4
WATCH_SAFETY = 2.0


def pair_watch_needed(plan: dict, fibre_ke, vmax: float) -> bool:
    """Whether the closest pair must be watched until the next check: always with
    run.overlap_watch = "always"; with "auto" while the largest fibre energies (``fibre_ke``, J, one
    per fibre) plus gravity's work on those fibres over a chunk at ``vmax`` could fill a contact's
    spring to run.max_overlap (``plan["pair_watch"]["energy"]``)."""
    w = plan["pair_watch"]
    if w["mode"] == "always":
        return True
    top = sorted((float(e) for e in fibre_ke), reverse=True)[:WATCH_FIBRES]
    t = plan["chunk_steps"] * plan["timestep"]
    gain = WATCH_FIBRES * w["fibre_mass"] * mech.G_ACCEL * (max(vmax, 0.0) * t + 0.5 * mech.G_ACCEL * t * t)
    return not math.isfinite(sum(top)) or WATCH_SAFETY * (sum(top) + gain) >= w["energy"]


@dataclass
class PourMonitor:
    plan: dict
    held: int = 0  # steps the bed has been at rest
    worst: float = 0.0  # worst overlap / d
    worst_strain: float = 0.0
    warned: bool = False  # the overlap passed the design value 0.05 d
    chunks: int = 0
    next_file: str = "a"
    fill_end_step: int | None = None
    ke_peak: float = 0.0  # since the last release
    layers_released: int = 1
    last_release_step: int = 0
    release_steps: list = field(default_factory=list)
    entered: list = field(default_factory=list)  # stream and column: the fibres in the simulation
    fibre_steps: int = 0  # steps times fibres in the simulation, summed: what the engine integrated
    seen_step: int = 0  # the step of the last check
    warnings: list = field(default_factory=list)
    extra: dict = field(default_factory=dict)  # an engine's own counters, kept in checkpoints
    # the earlier sittings of an interrupted run: their wall time up to the checkpoint this one went on
    # from, and how many there were (None: a checkpoint of a fibreflow that did not count them)
    wall_s: float | None = 0.0
    sittings: int | None = 0

    def __post_init__(self):
        self._t0 = time.perf_counter()  # this sitting's start (not a field: never in a checkpoint)

    @classmethod
    def resume(cls, plan: dict, state: dict | None) -> "PourMonitor":
        """A monitor with the counters of a checkpoint (checkpoint.json, validated by
        ``check_checkpoint``), or a fresh one."""
        state = dict(state or {})
        for k in ("file", "step", "file_sha256"):  # the restart file's, not the monitor's
            state.pop(k, None)
        mon = cls(plan, **state)
        if plan.get("all_in") and not mon.entered:
            mon.entered = list(range(plan["count"]))
        if mon.layered and mon.layers_released > mon.n_layers or len(mon.entered) > plan.get("count", 0) and not mon.layered:
            raise RunFileError(f"checkpoint.json: layers_released = {mon.layers_released}, {len(mon.entered)} fibres "
                               f"entered: beyond this scene's {mon.n_layers} layers or {plan.get('count')} fibres")
        return mon

    @property
    def layered(self) -> bool:
        return self.plan.get("fill", "layers") == "layers"

    @property
    def n_layers(self) -> int:
        return len(self.plan["layers"]) if self.layered else 0

    @property
    def filling(self) -> bool:
        """Fibres are still waiting to enter (parked layers, or a stream or column not all in)."""
        if self.layered:
            return self.layers_released < self.n_layers
        return len(self.entered) < self.plan["count"]

    @property
    def n_released(self) -> int:
        if self.layered:
            return sum(l["n_fibres"] for l in self.plan["layers"][: self.layers_released])
        return len(self.entered)

    def entered_now(self, step: int) -> None:
        """Fibres of a stream or a column entered at this check (the feeder appended them)."""
        self.last_release_step = step
        self.ke_peak = 0.0

    def warn(self, message: str) -> None:
        self.warnings.append(message)

    def observe(self, step: int, ke: float, vmax: float, overlap: float, strain: float = 0.0,
                strain_name: str = "bond strain") -> str | None:
        """Record one check; the reason to stop the run as failed, or None."""
        p = self.plan
        self.chunks += 1
        self.fibre_steps += (step - self.seen_step) * self.n_released
        self.seen_step = step
        self.worst = max(self.worst, overlap)
        self.worst_strain = max(self.worst_strain, strain)
        if not (math.isfinite(ke) and math.isfinite(vmax)):
            return (f"non-finite kinetic energy or speed at step {step}: the integration blew up; a shorter "
                    f"run.timestep (or run.timestep_safety), or an angular-velocity limit (run.omega_limit_fill)")
        if overlap > p["max_overlap"]:
            return (f"overlap {overlap:.3g} d at step {step} exceeds run.max_overlap = {p['max_overlap']:g}: "
                    f"the contacts are too soft for these impacts; a stiffer contact (contact.stiffness_scale) "
                    f"or slower impacts (pour.initial_speed, pour.drop_height)")
        if overlap > p["warn_overlap"] and not self.warned:
            self.warn(f"overlap {overlap:.3g} d above the design value 0.05 d at step {step}")
            self.warned = True
        if self.worst_strain > p["max_bond_strain"]:
            return (f"{strain_name} {self.worst_strain:.3g} at step {step} exceeds "
                    f"run.max_bond_strain = {p['max_bond_strain']:g}: the joints are pulled apart; slower "
                    f"impacts (pour.initial_speed, pour.drop_height) or a shorter run.timestep")
        return None

    def release_due(self, step: int, ke: float) -> bool:
        """The last layer has landed (kinetic energy per fibre below the bound, and it has had the
        time to fall its drop height): release the next."""
        return (self.layered and self.filling and ke < self.plan["release_ke"]
                and step - self.last_release_step >= self.plan.get("release_min_steps", 0))

    def released(self, step: int) -> None:
        self.layers_released += 1
        self.last_release_step = step
        self.release_steps.append(step)
        self.ke_peak = 0.0

    def fill_over(self, step: int, ke: float, filling: bool) -> bool:
        """True once, at the check where the fill ends: no layer was parked at this check and the
        kinetic energy per fibre has fallen below fill_end_fraction of its peak."""
        self.ke_peak = max(self.ke_peak, ke)
        if self.fill_end_step is None and not filling and ke < self.plan["fill_end_fraction"] * self.ke_peak:
            self.fill_end_step = step
            return True
        return False

    def settled(self, n: int, ke: float, vmax: float, filling: bool) -> bool:
        """The bed has been at rest for settle.hold_time: kinetic energy per fibre and fastest speed
        below their bounds, or the kinetic energy alone below the quiet bound (a single rocking pair
        of near-parallel fibres can keep the fastest point above its bound in a bed otherwise still)."""
        p = self.plan
        quiet = ke < p.get("quiet_ke", 0.0)
        at_rest = not filling and ke < p["ke_per_fibre"] and (vmax < p["max_speed"] or quiet)
        self.held = self.held + n if at_rest else 0
        return at_rest and self.held >= p["hold_steps"]  # hold_time = 0: at rest at this one check

    def checkpoint_due(self, step: int) -> bool:
        return self.chunks % self.plan["checkpoint_chunks"] == 0 and step < self.plan["max_steps"]

    def checkpoint(self, prefix: str, suffix: str, step: int) -> dict:
        """The next checkpoint's file name and everything checkpoint.json keeps; alternates a and b."""
        name = f"{prefix}.{self.next_file}{suffix}"
        self.next_file = "b" if self.next_file == "a" else "a"
        state = {k: v for k, v in asdict(self).items() if k != "plan"}
        # the sittings so far, this one included, as a resumed run will count them
        state["wall_s"] = None if self.wall_s is None else self.wall_s + time.perf_counter() - self._t0
        state["sittings"] = None if self.sittings is None else self.sittings + 1
        return {"file": name, "step": step, **state}

    def result(self, status: str, reason: str, steps: int) -> dict:
        p = self.plan
        if status == "max_time" and self.filling and not p.get("allow_partial_fill", False):
            status = "incomplete"  # not a bed of the scene's fibres: said so, never exit 0 silently
            reason = (f"max_time reached with {self.n_released} of {p.get('count', self.n_released)} fibres in "
                      "the simulation")
        return {"status": status, "reason": reason, "steps": steps, "max_overlap_over_d": self.worst,
                "max_bond_strain": self.worst_strain, "overlap_warning": self.warned,
                "fill_end_time": None if self.fill_end_step is None else self.fill_end_step * p["timestep"],
                "layers_released": self.layers_released, "layers": self.n_layers,
                "release_steps": self.release_steps, "warnings": self.warnings,
                "fibres_released": self.n_released, "fibre_steps": self.fibre_steps,
                "last_entry_time": self.last_release_step * p["timestep"],
                "sittings": None if self.sittings is None else self.sittings + 1,
                "wall_time_earlier_s": self.wall_s}


def add_wall_time(summary: dict, wall: float) -> None:
    """A pour's summary gets this sitting's wall time (``wall_time_s``) and the run's over all its
    sittings (``wall_time_total_s``: the earlier ones up to the checkpoint this one went on from, the
    result's ``wall_time_earlier_s``; None when a checkpoint did not record them)."""
    earlier = summary.pop("wall_time_earlier_s", 0.0)
    summary["wall_time_s"] = wall
    summary["wall_time_total_s"] = None if earlier is None else earlier + wall


class WallParts:
    """Wall time of a run's process by part (summary.json ``wall_parts_s``): ``steps`` (the engine's
    time stepping), ``fill`` (fibres entering or released: finding their places, letting them in),
    ``checkpoints``, ``dumps``, ``watch`` (LAMMPS: deciding whether the closest pair is watched until
    the next check, docs/model.md "Overlap watch"). What it leaves out (start-up, the analysis) is the rest of
    ``wall_time_s``. Use: ``with parts("steps"): ...``."""

    def __init__(self):
        self.s: dict[str, float] = {}
        self._name = ""

    def __call__(self, name: str) -> "WallParts":
        self._name = name
        return self

    def __enter__(self):
        self._t = time.perf_counter()

    def __exit__(self, *exc):
        self.s[self._name] = self.s.get(self._name, 0.0) + time.perf_counter() - self._t

    def rounded(self) -> dict[str, float]:
        return {k: round(v, 3) for k, v in self.s.items()}


# what checkpoint.json may hold, besides "file" and "step": the monitor's counters, and the engines'
# own counters in "extra" (the reference engine's worst joint bend and twist)
_COUNTERS = {"held": "count", "worst": "number", "worst_strain": "number", "warned": "bool", "chunks": "count",
             "next_file": ("a", "b"), "fill_end_step": "count|null", "ke_peak": "number",
             "layers_released": "count", "last_release_step": "count", "release_steps": "counts",
             "entered": "counts", "fibre_steps": "count", "seen_step": "count", "warnings": "texts",
             "extra": "extra", "wall_s": "number|null", "sittings": "count|null"}
# counters a checkpoint of an earlier fibreflow may lack: None (not known) when missing
_OPTIONAL = ("wall_s", "sittings")
_EXTRA = {"worst_bend": "number", "worst_twist": "number", "warned_joint": "bool", "pair_watch_steps": "count",
          # run.sleep on LAMMPS (engines/lammps/sleepers.py): the fibres asleep, each fibre's quiet time,
          # the rigid sleepers' bodies at rest, the atom-steps slept and live, the fibres woken
          "asleep": "counts", "quiet_s": "numbers", "sleeper_bodies": "texts", "slept_atom_steps": "count",
          "live_atom_steps": "count", "wakes": "count"}
assert set(_COUNTERS) == {f.name for f in fields(PourMonitor)} - {"plan"}


def _check(where: str, key: str, kind, v):
    def bad(why: str):
        return RunFileError(f"{where}: {shown(key)} = {shown(repr(v))}: {why}")

    if isinstance(kind, tuple):
        if v not in kind:
            raise bad("allowed: one of " + ", ".join(map(repr, kind)))
    elif kind == "bool":
        if not isinstance(v, bool):
            raise bad("allowed: true or false")
    elif kind in ("count", "count|null"):
        if v is None and kind == "count|null":
            return
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise bad("allowed: an integer >= 0" + (" or null" if kind == "count|null" else ""))
    elif kind in ("number", "number|null"):
        if v is None and kind == "number|null":
            return
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise bad("allowed: a finite number >= 0" + (" or null" if kind == "number|null" else ""))
    elif kind == "counts":
        if not isinstance(v, list):
            raise bad("allowed: a list of integers >= 0")
        for x in v:
            _check(where, key + "[]", "count", x)
    elif kind == "numbers":
        if not isinstance(v, list):
            raise bad("allowed: a list of finite numbers >= 0")
        for x in v:
            _check(where, key + "[]", "number", x)
    elif kind == "texts":
        if not isinstance(v, list) or not all(isinstance(x, str) and len(x) <= 1000 and x.isprintable() for x in v):
            raise bad("allowed: a list of printable texts of at most 1000 characters")
    elif kind == "extra":
        if not isinstance(v, dict):
            raise bad("allowed: a table")
        for k, x in v.items():
            if k not in _EXTRA:
                raise bad(f"unknown key {shown(k)!r}; allowed: " + ", ".join(_EXTRA))
            _check(where, f"extra.{k}", _EXTRA[k], x)


def check_checkpoint(state: object, files: tuple[str, ...], max_steps: int | None = None,
                     where: str = "checkpoint.json") -> dict:
    """A checkpoint as read back from a run directory, checked like a scene file: a table with
    "file" (one of ``files``, the restart names fibreflow writes), "step" and every counter of the
    monitor, each of its type and range; raises RunFileError naming the key otherwise. Nothing
    from it reaches a deck, the shell or the file system unchecked."""
    if not isinstance(state, dict):
        raise RunFileError(f"{where}: expected a table of keys, got {type(state).__name__}")
    for k in state:
        if k not in _COUNTERS and k not in ("file", "step", "file_sha256"):
            raise RunFileError(f"{where}: {shown(k)!r} is not a known key; allowed: file, step, file_sha256, "
                               + ", ".join(_COUNTERS))
    sha = state.get("file_sha256")
    if sha is not None and not (isinstance(sha, str) and len(sha) == 64 and all(c in "0123456789abcdef" for c in sha)):
        raise RunFileError(f"{where}: file_sha256 = {shown(repr(sha))}: allowed: 64 hexadecimal digits")
    for k in ("file", "step", *_COUNTERS):
        if k not in state and k not in _OPTIONAL:
            raise RunFileError(f"{where}: the key {k!r} is missing")
    state = {**dict.fromkeys(_OPTIONAL), **state}
    _check(where, "file", tuple(files), state["file"])
    _check(where, "step", "count", state["step"])
    if max_steps is not None and state["step"] > max_steps:
        raise RunFileError(f"{where}: step = {state['step']}: beyond the run's {max_steps} steps")
    for k, kind in _COUNTERS.items():
        _check(where, k, kind, state[k])
    return dict(state)
