"""The bend and torsion scenes (the paper's Figs 2 and 3) on the reference engine: one fibre of
jointed spherocylinders along +x, its first element held, recorded into the same files as the
LAMMPS decks write, and measured by the same functions (fibreflow.plan.single)."""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from ... import mechanics as mech
from ...plan import single as measure
from ...scene import Scene
from .model import P_CV, P_CW, P_WDRIVE, RefModel, choose_timestep, params, ref_model
from .state import State, fibre_elements

SAMPLES_PER_PERIOD = measure.SAMPLES_PER_PERIOD


def bend_theory(scene: Scene, m: RefModel) -> dict:
    """Rigid links with rotational springs (Appendix A) on this engine's geometry: joints at
    k L_e, element centres at (k + 1/2) L_e, the joint's translational spring as shear."""
    g = mech.G_ACCEL * scene["bend"]["gravity_scale"]
    n = m.n_elem
    joint_x = np.arange(1, n) * m.L_e
    com_x = (np.arange(n) + 0.5) * m.L_e
    masses = np.full(n, m.element.mass)
    delta = mech.link_chain_tip_deflection(joint_x, com_x, masses, m.joint["kb"], n * m.L_e, g, k_shear=m.joint["k"])
    _, M, K = mech.link_chain_matrices(joint_x, com_x, masses, np.full(n, m.element.i_transverse), m.joint["kb"])
    T = mech.lowest_period(M, K)
    return {"theory": delta, "theory_name": "rigid links with rotational springs, small deflection (Appendix A)",
            "period_theory": T, "period_theory_name": "linearised link chain, lowest mode",
            **measure.damping_theory(m.joint["cb"] / m.joint["kb"], T)}


def torsion_theory(m: RefModel) -> dict:
    n_free = m.n_elem - 1
    M, K = mech.torsion_chain_matrices([m.element.i_axial] * n_free, [m.joint["kt"]] * n_free)
    T = mech.lowest_period(M, K)
    return {"period_theory": T, "period_theory_name": "fixed-free torsion chain of the elements, lowest mode",
            "period_theory_real_fibre": T, "length": n_free * m.L_e}


def _one_fibre(scene: Scene, m: RefModel, dt: float, gravity: float) -> State:
    el = fibre_elements(m, [[0.0, 0.0, 0.0]], [[1.0, 0.0, 0.0]])
    mode = np.zeros(m.n_elem)
    mode[0] = 1  # the clamp: the first element held still
    return State(active=np.ones(m.n_elem), mode=mode, prm=params(m, scene, dt, gravity=gravity), **el)


def _record(path: Path, rows: list, header: str) -> None:
    from ...rundir import atomic_write

    atomic_write(path, f"# {header}\n" + "".join(" ".join(repr(float(v)) for v in r) + "\n" for r in rows))


def _tip(state: State) -> tuple[float, float]:
    """z and vz of the free end's sphere centre (end b of the last element)."""
    h = state.prm[2]
    w = state.omega()[-1]
    arm = h * state.u[-1]
    return float(state.x[-1, 2] + arm[2]), float(state.v[-1, 2] + np.cross(w, arm)[2])


def run_bend(scene: Scene, out: Path, summary: dict) -> dict:
    m = ref_model(scene)
    sec = scene["bend"]
    th = bend_theory(scene, m)
    dt, governs, limits = choose_timestep(scene, m, contacts_per_body=0)
    summary.update(timestep=dt, timestep_governs=governs, timestep_limits=limits)
    T = th["period_theory"]
    st = _one_fibre(scene, m, dt, mech.G_ACCEL * sec["gravity_scale"])
    every = max(1, int(T / dt / SAMPLES_PER_PERIOD))
    n_dyn = math.ceil(sec["periods"] * T / dt)
    n_sta = math.ceil(sec["settle_periods"] * T / dt)
    t0 = time.perf_counter()
    rows = []
    while st.step < n_dyn:
        st.run(min(every, n_dyn - st.step))
        rows.append((st.step, st.step * dt, *_tip(st)))
    _record(out / "bend_dynamic.txt", rows, "step time tip_z tip_vz (reference engine, free oscillation)")
    st.prm[P_CV] = 2.0 * sec["settle_damping"] * (2 * math.pi / T) * m.element.mass  # settle_damping of mode 1
    st.refresh()
    rows = []
    while st.step < n_dyn + n_sta:
        st.run(min(every, n_dyn + n_sta - st.step))
        rows.append((st.step, st.step * dt, *_tip(st)))
    _record(out / "bend_static.txt", rows, "step time tip_z tip_vz (reference engine, damped)")
    wall = time.perf_counter() - t0
    summary.update(steps=st.step, wall_time_s=wall, atom_steps_per_s=st.step * st.n / wall,
                   simulated_time=st.step * dt)
    summary.update(measure.measure_bend(out, {"theory": th}))
    return summary


def run_torsion(scene: Scene, out: Path, summary: dict) -> dict:
    m = ref_model(scene)
    sec = scene["torsion"]
    th = torsion_theory(m)
    dt, governs, limits = choose_timestep(scene, m, contacts_per_body=0)
    summary.update(timestep=dt, timestep_governs=governs, timestep_limits=limits)
    T = th["period_theory"]
    st = _one_fibre(scene, m, dt, 0.0)
    phi = sec["twist_angle"]
    n_ramp = math.ceil(sec["ramp_periods"] * T / dt)
    n_sta = math.ceil(sec["settle_periods"] * T / dt)
    n_free = math.ceil(1.1 * sec["periods"] * T / dt)
    every = max(1, int(T / dt / SAMPLES_PER_PERIOD))
    last = m.n_elem - 1
    t0 = time.perf_counter()
    # the far element turned about the fibre axis to the twist angle at a steady rate
    st.mode[last] = 2
    st.prm[P_WDRIVE] = phi / (n_ramp * dt)
    st.L[last] = m.element.i_axial * st.prm[P_WDRIVE] * st.u[last]
    st.refresh()
    st.run(n_ramp)
    st.mode[last] = 1  # held at the twist
    st.L[last] = 0.0
    st.prm[P_CW] = 2.0 * sec["settle_damping"] * (2 * math.pi / T) * m.element.i_axial
    st.refresh()
    rows = []
    end = st.step + n_sta
    while st.step < end:
        st.run(min(every, end - st.step))
        rows.append((st.step, st.step * dt, st.T[0, 0], st.T[last, 0]))
    _record(out / "torsion_static.txt", rows, "step time torque_clamp torque_drive (x, N m; reference engine)")
    st.prm[P_CW] = 0.0
    st.mode[last] = 0  # let go
    st.refresh()
    rows = []
    end = st.step + n_free
    while st.step < end:
        st.run(min(every, end - st.step))
        rows.append((st.step, st.step * dt, st.omega()[last, 0], st.T[0, 0]))
    _record(out / "torsion_free.txt", rows, "step time omega_x_drive torque_clamp (reference engine)")
    wall = time.perf_counter() - t0
    summary.update(steps=st.step, wall_time_s=wall, atom_steps_per_s=st.step * st.n / wall,
                   simulated_time=st.step * dt)
    summary.update(measure.measure_torsion(out, {"theory": th, "kind": "joints", "twist_angle": phi}, scene))
    return summary
