# The Yade deck of the flexible-fibre peer (benchmarks/peers/yade.py writes params.json and runs
# `yade -n -x yade_pour.py` in the run directory with FIBREFLOW_YADE_PARAMS naming it). Each fibre
# is a chain of Yade grid nodes joined by grid connections (yade.gridpfacet): the nodes' cohesive
# bonds are Euler-Bernoulli beams (k_r = E I / L_e, k_tw = G J / L_e: Appendix A's joints), the
# connections are the fibre's cylinders, in contact with each other along their axes. Nodes touch the
# floor (a wall) and the vessel (facets). The fibres enter as fibreflow's stream plans them (place,
# axis, velocity, arrival time), drop_height above what is under them; the run stops by fibreflow's
# rest rule. The last state goes to final_nodes.txt (one line per node: fibre, node, x y z, vx vy vz).
import json
import math
import os
import random
import time

import numpy as np

from yade import *  # noqa: F401,F403 (Yade's own namespace: O, engines, materials)
from yade import geom
from yade.gridpfacet import gridConnection, gridNode

P = json.load(open(os.environ["FIBREFLOW_YADE_PARAMS"]))
NODE, CONN, WALL = 6, 1, 2  # masks: nodes touch walls (bit 2), connections touch connections (bit 1)
O.avoidSelfInteractionMask = 4  # nodes do not touch nodes: two fibres meet along their connections

O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_GridConnection_Aabb(), Bo1_Sphere_Aabb(), Bo1_Wall_Aabb(), Bo1_Facet_Aabb()],
                          verletDist=P["skin"]),
    InteractionLoop(
        [Ig2_GridNode_GridNode_GridNodeGeom6D(), Ig2_GridConnection_GridConnection_GridCoGridCoGeom(),
         Ig2_Wall_Sphere_ScGeom(), Ig2_Facet_Sphere_ScGeom()],
        [Ip2_CohFrictMat_CohFrictMat_CohFrictPhys(setCohesionNow=True, setCohesionOnNewContacts=False),
         Ip2_FrictMat_FrictMat_FrictPhys()],
        [Law2_ScGeom6D_CohFrictPhys_CohesionMoment(), Law2_GridCoGridCoGeom_FrictPhys_CundallStrack(),
         Law2_ScGeom_FrictPhys_CundallStrack()]),
    NewtonIntegrator(gravity=(0, 0, -9.81), damping=P["local_damping"], label="newton"),
    PyRunner(command="check()", iterPeriod=P["check_steps"], label="checker"),
    PyRunner(command="audit()", iterPeriod=P["check_steps"] * 5, label="auditor"),
]
# a viscous drag, time constant spin_drag_time (the peer's default, yade.py), on each node's spin
# across its fibre's axis, the motion the connections' friction torque drives and their contact does
# not see (yade_spin_audit.py; 0 or absent: none)
SPIN_DRAG_STEPS = 10
if P.get("spin_drag_time"):
    O.engines = O.engines + [PyRunner(command="spin_drag()", iterPeriod=SPIN_DRAG_STEPS, label="drag")]
O.dt = P["dt"]
r = P["d"] / 2.0
O.materials.append(CohFrictMat(young=P["young"], poisson=P["beam_poisson"], density=P["density"],
                               frictionAngle=math.atan(P["friction"]), normalCohesion=1e30, shearCohesion=1e30,
                               momentRotationLaw=True, label="node"))
O.materials.append(FrictMat(young=P["contact_young"], poisson=1.0, density=P["density"],
                            frictionAngle=math.atan(P.get("conn_friction", P["friction"])), label="conn"))
O.materials.append(FrictMat(young=P["wall_young"], poisson=1.0, density=0.0,
                            frictionAngle=math.atan(P["wall_friction"]), label="wall"))
# a facet's contact takes twice the node's radius as its own (measured: Yade's kn), so half the modulus
O.materials.append(FrictMat(young=P["wall_young"] / 2.0, poisson=1.0, density=0.0,
                            frictionAngle=math.atan(P["wall_friction"]), label="side"))
floor = O.bodies.append(wall((0, 0, 0), axis=2, sense=1, material="wall", mask=WALL))
O.bodies.append(geom.facetCylinder((0, 0, P["height"] / 2), P["R"], P["height"], segmentsNumber=P["segments"],
                                   wallMask=4, material="side", mask=WALL))

fibres = []  # node ids of each fibre that is in
entered = [False] * len(P["arrival"])
state = {"quiet": 0, "t0": time.time(), "shown": time.time()}
PROGRESS_EVERY = 30.0  # s of wall time between progress lines (yade.py streams them to yade.out)
O.timingEnabled = True  # each engine's share of the time, in yade_result.json: where a peer's time goes


ATTEMPTS = 20  # places a waiting fibre tries, its planned one first (fibreflow's stream: the same number)
NONE = -1e30  # a cell with nothing in it


def axis_points(a, b, cell):
    """Points along the segment a-b no further apart than a cell seen from above."""
    m = max(2, int(math.ceil(math.hypot(b[0] - a[0], b[1] - a[1]) / cell)) + 1)
    return [a + (b - a) * (k / (m - 1)) for k in range(m)]


def cell_of(q, nc):
    """The height maps' cell (i, j) over the point q, the vessel's cross-section from -R to R."""
    cell, R = P["d"], P["R"]
    return min(max(int((q[0] + R) / cell), 0), nc - 1), min(max(int((q[1] + R) / cell), 0), nc - 1)


def height_maps():
    """fibreflow's TopMap, in the peer's terms: over square cells of a diameter across the vessel,
    the highest point of the fibres' axes (their connections, sampled a cell apart) that is not
    falling, and of those falling (moving down faster than fibreflow's fall_speed, the stream
    plan's: half the slowest speed a fibre let go has at the next check)."""
    cell, R = P["d"], P["R"]
    nc = int(math.ceil(2 * R / cell)) + 1
    ground, fall = np.full((nc, nc), NONE), np.full((nc, nc), NONE)
    for ids in fibres:
        sts = [O.bodies[i].state for i in ids]
        for k in range(len(ids) - 1):
            pa, pb = np.array(sts[k].pos), np.array(sts[k + 1].pos)
            falling = 0.5 * (sts[k].vel[2] + sts[k + 1].vel[2]) < -P["fall_speed"]
            m = fall if falling else ground
            for q in axis_points(pa, pb, cell):
                i, j = cell_of(q, nc)
                m[i, j] = max(m[i, j], q[2])
    return ground, fall


def enter(f, maps):
    """Let fibre f go with its lowest point drop above the highest resting axis point under it (or
    the floor), at its planned place or, while a falling fibre is in the way there (one under the
    fibre higher than a diameter below that place), at one of ATTEMPTS - 1 places drawn in the
    vessel, as fibreflow's stream does; False (it waits for the next check) when none is free. A
    fibre let go marks its footprint as falling for the fibres after it. Without the falling map,
    each new fibre went above the last and a 300-fibre pour's column reached 23 m (2026-12-21)."""
    ground, fall = maps
    u = np.array(P["axes"][f])
    le, n, d, cell, R = P["L_e"], P["n_elem"], P["d"], P["d"], P["R"]
    length = le * n
    nc = ground.shape[0]
    room = max(R - 0.5 * length * math.hypot(u[0], u[1]) - d, 0.0)
    draw = random.Random(P["seed"] * 1000003 + f)
    for attempt in range(ATTEMPTS):
        if attempt == 0:
            x, y = P["xy"][f]
        else:
            rr, ph = room * math.sqrt(draw.random()), 2 * math.pi * draw.random()
            x, y = rr * math.cos(ph), rr * math.sin(ph)
        a = np.array([x, y, 0.0]) - 0.5 * length * u
        under = []
        g_max = f_max = NONE
        for q in axis_points(a, a + length * u, cell):
            i, j = cell_of(q, nc)
            rise = q[2] - a[2]
            under.append((i, j, rise))
            g_max, f_max = max(g_max, ground[i, j] - rise), max(f_max, fall[i, j] - rise)
        low = max(g_max + d, d / 2) + P["drop"]  # the first node's height
        if f_max + d < low:
            break
    else:
        return False
    for i, j, rise in under:
        fall[i, j] = max(fall[i, j], low + rise)
    ids = []
    for k in range(n + 1):
        pos = (a[0] + u[0] * le * k, a[1] + u[1] * le * k, low + u[2] * le * k)
        b = O.bodies[O.bodies.append(gridNode(pos, r, wire=False, fixed=False, material="node"))]
        b.mask, b.bounded = NODE, True
        ids.append(b.id)
    for k in range(n):
        c = O.bodies[O.bodies.append(gridConnection(ids[k], ids[k + 1], r, material="conn"))]
        c.mask = CONN
    # the real fibre's mass over the nodes as Yade shares a chain's (ends half), inertia alike
    share = [0.5 if k in (0, n) else 1.0 for k in range(n + 1)]
    for k, i in enumerate(ids):
        st = O.bodies[i].state
        m = P["mass"] * share[k] / n
        # node_inertia_scale (absent: 1): a node's spin inertia times it, a trial against the spins'
        # energy (yade_spin_audit.py); a grid fibre's turn across its axis is in its nodes' translations
        st.inertia = (st.inertia * (m / st.mass) if st.mass > 0 else st.inertia) * P.get("node_inertia_scale", 1.0)
        st.mass = m
        st.vel = tuple(P["v"][f])
    fibres.append(ids)
    entered[f] = True
    return True


def kinetic():
    ke, vmax = 0.0, 0.0
    for ids in fibres:
        for i in ids:
            st = O.bodies[i].state
            v2 = st.vel.squaredNorm()
            ke += 0.5 * st.mass * v2 + 0.5 * sum(st.inertia[a] * st.angVel[a] ** 2 for a in range(3))
            vmax = max(vmax, math.sqrt(v2))
    return ke / max(len(fibres), 1), vmax


def finish(status):
    with open("final_nodes.txt", "w") as fh:
        for f, ids in enumerate(fibres):
            for k, i in enumerate(ids):
                st = O.bodies[i].state
                fh.write(f"{f} {k} {st.pos[0]!r} {st.pos[1]!r} {st.pos[2]!r} {st.vel[0]!r} {st.vel[1]!r} {st.vel[2]!r}\n")
    kn = {}  # one normal stiffness of each kind of contact, as Yade made it (a check of the mapping)
    for i in O.interactions:
        if i.isReal:
            kind = "-".join(sorted((type(O.bodies[i.id1].shape).__name__, type(O.bodies[i.id2].shape).__name__)))
            kn.setdefault(kind, i.phys.kn)
    ke, vmax = kinetic()
    engine_s = {e.label or type(e).__name__: e.execTime * 1e-9 for e in O.engines}
    json.dump({"status": status, "steps": O.iter, "simulated_time": O.time, "fibres": len(fibres),
               "wall_time_s": time.time() - state["t0"], "ke_per_fibre": ke, "vmax": vmax, "kn": kn,
               "engine_s": engine_s}, open("yade_result.json", "w"))
    print(f"FIBREFLOW_END {status} steps {O.iter} fibres {len(fibres)}", flush=True)
    O.pause()


def audit():
    """A line of the nodes' kinetic energy: translation, spin about the fibre's axis, spin across it
    (benchmarks/peers/yade_spin_audit.py reads these)."""
    kt = axial = across = 0.0
    for ids in fibres:
        for k, i in enumerate(ids):
            st = O.bodies[i].state
            a = O.bodies[ids[min(k + 1, len(ids) - 1)]].state.pos - O.bodies[ids[max(k - 1, 0)]].state.pos
            a = a / a.norm()
            w, inertia = st.angVel, st.inertia[0]  # a node's inertia is a sphere's: isotropic
            wa = w.dot(a)
            kt += 0.5 * st.mass * st.vel.squaredNorm()
            axial += 0.5 * inertia * wa * wa
            across += 0.5 * inertia * (w.squaredNorm() - wa * wa)
    print(f"AUDIT {O.time!r} {len(fibres)} {kt!r} {axial!r} {across!r}", flush=True)


def spin_drag():
    keep = math.exp(-SPIN_DRAG_STEPS * O.dt / P["spin_drag_time"])
    for ids in fibres:
        for k, i in enumerate(ids):
            st = O.bodies[i].state
            a = O.bodies[ids[min(k + 1, len(ids) - 1)]].state.pos - O.bodies[ids[max(k - 1, 0)]].state.pos
            a = a / a.norm()
            w = st.angVel
            along = a * w.dot(a)
            st.angVel = along + (w - along) * keep


def check():
    t = O.time
    due = [f for f, a in enumerate(P["arrival"]) if not entered[f] and a <= t]
    if due:
        maps = height_maps()
        for f in due:
            enter(f, maps)
    ke, vmax = kinetic()
    if all(entered) and ke <= P["ke_per_fibre"] and vmax <= P["max_speed"]:
        state["quiet"] += 1
    else:
        state["quiet"] = 0
    now = time.time()
    if now - state["shown"] >= PROGRESS_EVERY:
        state["shown"] = now
        print(f"PROGRESS t {t:.3f} s of {P['max_time']:g}, {now - state['t0']:.0f} s wall, steps {O.iter}, "
              f"fibres in {len(fibres)}/{len(entered)}, ke/fibre {ke:.2e} J, vmax {vmax:.2e} m/s", flush=True)
    if state["quiet"] >= P["hold_checks"]:
        finish("settled")
    elif t >= P["max_time"]:
        finish("max_time")


check()  # the first fibres before the first step
O.run()
O.wait()
