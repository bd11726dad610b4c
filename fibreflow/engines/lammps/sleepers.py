"""run.sleep on LAMMPS, the worker's side (docs/model.md, "Sleeping fibres"): which fibres fall
asleep at a check (plan.sleep's rule, as on the reference engine) and which wake after a chunk, and
the moves between the deck's groups awake and asleep (templates/pour_steps.lmp.j2, blocks sleep,
wake, bodies and sleep_forces). Runs inside the worker, on every rank alike: the gathers and
scatters are collective and every rank sees the same arrays.

A sleeping sphere feels its contacts alone (no gravity, wall or bond acts on it), which in a bed
at rest carry many weights. Its reference force d_f0 is what it carried when it fell asleep; at
every move between the groups each other sleeper's reference moves by what the move changed in its
force at the same positions (a neighbour's velocities set to zero as it falls asleep), so a
sleeper wakes on what awake fibres do to it: the deck's wake watch (templates/pour.lmp.j2) stops a
chunk where a sleeping sphere's force departs from d_f0 by more than run.sleep_wake_push of the
fibre's weight, and the worker wakes the fibres whose spheres do."""
from __future__ import annotations

import ctypes

import numpy as np
from scipy.spatial import cKDTree

from ...plan import sleep as sleep_rule
from .entries import BODIES_FILE, RIGID_RECORD, at_rest, id_ranges, read_bodies, write_bodies


class Sleepers:
    def __init__(self, plan: dict, extra: dict):
        """The sleep book of a pour, from a checkpoint's ``extra`` (the monitor's) or anew; it is
        written back there by ``keep``."""
        self.rule = plan["sleep"]
        self.nf, self.ns, self.d = plan["n_fibres"], plan["spheres"], plan["d"]
        self.rigid_fibres = plan["model_kind"] == "rigid"
        self.asleep = np.zeros(self.nf, bool)
        self.asleep[extra.get("asleep", [])] = True
        q = extra.get("quiet_s", [])
        self.held = np.array(q, float) if len(q) == self.nf else np.zeros(self.nf)
        # a rigid sleeper's body as LAMMPS had it when it fell asleep, at rest: it wakes from there
        self.bodies = {int(l.split()[0]): l for l in extra.get("sleeper_bodies", [])}
        self.slept = int(extra.get("slept_atom_steps", 0))
        self.live = int(extra.get("live_atom_steps", 0))
        self.wakes = int(extra.get("wakes", 0))

    def keep(self, extra: dict) -> None:
        extra.update(asleep=np.flatnonzero(self.asleep).tolist(), quiet_s=[float(h) for h in self.held],
                     sleeper_bodies=[self.bodies[i] for i in sorted(self.bodies)], slept_atom_steps=self.slept,
                     live_atom_steps=self.live, wakes=self.wakes)

    def count(self, steps: int, in_sim: np.ndarray) -> None:
        self.slept += int(self.asleep.sum()) * self.ns * steps
        self.live += int(in_sim.sum()) * self.ns * steps

    def summary(self) -> dict:
        return {"sleep_share": round(self.slept / self.live, 4) if self.live else 0.0, "wakes": self.wakes,
                "asleep_at_end": int(self.asleep.sum())}

    def _gather(self, lmp, name: str) -> np.ndarray:
        return np.array(lmp.gather_atoms(name, 1, 3), float).reshape(self.nf * self.ns, 3)

    def _f0(self, lmp) -> np.ndarray:
        return np.column_stack([np.array(lmp.gather(f"d_f0{c}", 1, 1), float) for c in "xyz"])

    def _set_f0(self, lmp, f0: np.ndarray) -> None:
        for k, c in enumerate("xyz"):
            lmp.scatter(f"d_f0{c}", 1, 1, (ctypes.c_double * len(f0))(*f0[:, k].tolist()))

    # ------------------------------------------------------------------ the rules
    def due_wakes(self, lmp) -> np.ndarray:
        """The sleeping fibres to wake now: those with a sphere whose force departs from its d_f0 by
        more than the wake push in a component (the deck's watch, on the gathered state)."""
        if not self.asleep.any():
            return np.zeros(0, int)
        df = np.abs(self._gather(lmp, "f") - self._f0(lmp)).max(axis=1)
        pushed = np.repeat(self.asleep, self.ns) & (df > self.rule["wake_push"])
        return np.unique(np.flatnonzero(pushed) // self.ns)

    def due_sleep(self, lmp, in_sim: np.ndarray, elapsed: float) -> np.ndarray:
        """The awake fibres that fall asleep at this check: plan.sleep.fall_asleep's, and never the
        last one awake (the deck's integrator needs a body)."""
        awake = in_sim & ~self.asleep
        x, v = self._gather(lmp, "x"), self._gather(lmp, "v")
        fastest = np.linalg.norm(v, axis=1).reshape(self.nf, self.ns).max(axis=1)
        atoms = np.flatnonzero(np.repeat(in_sim, self.ns))
        pairs = atoms[cKDTree(x[atoms]).query_pairs(self.d, output_type="ndarray")] // self.ns
        pairs = pairs[pairs[:, 0] != pairs[:, 1]]
        self.held, fall = sleep_rule.fall_asleep(awake, fastest, pairs, self.held, elapsed, self.rule["speed"],
                                                 self.rule["hold_time"])
        if len(fall) and len(fall) == awake.sum():
            fall = fall[:-1]
        return fall

    # ------------------------------------------------------------------ the moves
    def move(self, lmp, steps: dict, rank: int, fall=(), wake=()) -> None:
        """Put ``fall`` to sleep and wake ``wake`` (fibre indices), make the bodies anew, and move
        every sleeper's reference force by what the move changed in it; the next run needs a setup.
        Waking alone changes no sleeper's force at the same positions (a woken fibre is at rest, as
        it slept, and its bonds are its own), so then the references stay as they are, with no
        setup of their own (one fewer per wake; the base case on 2 ranks woke 2309 times)."""
        fall, wake = np.asarray(fall, int), np.asarray(wake, int)
        before = self.asleep.copy()
        rebase = len(fall) > 0
        if rebase:
            fb, f0 = self._gather(lmp, "f"), self._f0(lmp)
        awake_bodies = None
        for block, which in (("sleep", fall), ("wake", wake)):
            if not len(which):
                continue
            lmp.command(f"variable ff_ids string \"{id_ranges(which, self.ns)}\"")
            lmp.command(f"include {steps[block]}")
            if self.rigid_fibres and awake_bodies is None:  # the bodies in the integrator before this move
                awake_bodies = read_bodies(RIGID_RECORD)
        if self.rigid_fibres:
            for f in fall:
                self.bodies[int(f) + 1] = at_rest(awake_bodies[int(f) + 1])
        self.asleep[fall] = True
        self.asleep[wake] = False
        self.held[wake] = 0.0
        self.wakes += len(wake)
        if self.rigid_fibres:
            bodies = {i: l for i, l in awake_bodies.items() if not self.asleep[i - 1]}
            bodies.update({int(f) + 1: self.bodies.pop(int(f) + 1) for f in wake})
            if rank == 0:
                write_bodies(BODIES_FILE, bodies, "as fibres sleep and wake")
        lmp.command(f"include {steps['bodies']}")
        if not rebase:
            return
        lmp.command(f"include {steps['sleep_forces']}")
        fa = self._gather(lmp, "f")
        still = np.repeat(before & self.asleep, self.ns)[:, None]
        new = np.repeat(self.asleep & ~before, self.ns)[:, None]
        self._set_f0(lmp, np.where(still, f0 + fa - fb, np.where(new, fa, 0.0)))
