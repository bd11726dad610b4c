"""What a late strike on a sleeping bed moves and wakes, from a run's dump (the hard case of
run.sleep: pour.late_count fibres arriving pour.late_delay after the rest; docs/model.md and
docs/reference.md, "Sleeping fibres").

A sleeping fibre's velocities are exactly zero in the dump on both engines (it is not integrated),
an awake one's are not, so each frame tells which fibres sleep. The frame that matters is the last
one before the first late fibre is in: the bed as the strike finds it. After it, a fibre asleep
there that moves in a later frame was woken; the woken fibres should be the strike's island,
every one of them reached from the late fibres (or from a fibre still awake before the strike)
through woken fibres within ``reach`` diameters of each other at some frame; and the fibres that
move faster than a speed after it can be set beside those of the same scene without sleep."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from .. import dumps

# points along a reference element (its two ends and between), about d/2 apart at lambda 10 and
# 3 elements: two touching elements then have points within (1 + 1/4) d of each other
ELEMENT_POINTS = 7


def _frame(buf, fr: dumps.Frame):
    r = dumps.rows(buf, fr)
    col = {c: r[:, i] for i, c in enumerate(fr.columns)}
    mol = col["mol"].astype(int) - 1
    if "ax" in col:  # reference engine: an element's ends a and b
        a = np.column_stack([col["ax"], col["ay"], col["az"]])
        b = np.column_stack([col["bx"], col["by"], col["bz"]])
        s = np.linspace(0.0, 1.0, ELEMENT_POINTS)[:, None, None]
        pts, owner = (a + (b - a) * s).reshape(-1, 3), np.tile(mol, ELEMENT_POINTS)
    else:  # LAMMPS: sphere centres
        pts, owner = np.column_stack([col["x"], col["y"], col["z"]]), mol
    speed = np.linalg.norm(np.column_stack([col["vx"], col["vy"], col["vz"]]), axis=1)
    return mol, col["released"] > 0, speed, pts, owner


def late_strike(rundir: Path, late_count: int, d: float, speeds=(0.005, 0.01, 0.05), shifts=(0.01, 0.1),
                reach: float = 1.5) -> dict:
    """The strike of the last ``late_count`` fibres on the bed, from ``rundir``'s dump.lammpstrj
    (frames every run.dump_interval; a fine interval sees every fibre that moves). Returns the
    fibres of the bed (those not late), how many slept in the last frame before the first late
    fibre was in, how many of those were woken after it, how many woken fibres no chain of woken
    fibres within ``reach`` d links to the strike (``unreached``; 0 for an island), and for each of
    ``speeds`` (m/s) how many fibres of the bed moved faster after it (``moved``) and for each of
    ``shifts`` (in d) how many ended further than that from where they were before it (their
    farthest point: ``shifted``)."""
    path = Path(rundir) / "dump.lammpstrj"
    buf = path.read_bytes()
    frames = dumps.index(path)
    nf = None
    before, woken, fastest, links, awake0 = None, None, None, [], None
    for fr in frames:
        mol, released, speed, pts, owner = _frame(buf, fr)
        if nf is None:
            nf = int(mol.max()) + 1
            late = np.arange(nf - late_count, nf)
            bed = np.arange(nf - late_count)
        inside = np.zeros(nf, bool)
        np.logical_or.at(inside, mol, released)
        fast = np.zeros(nf)
        np.maximum.at(fast, mol, np.where(released, speed, 0.0))
        if not inside[late].any():
            before = inside & (fast == 0.0)  # asleep as the strike finds the bed
            awake0 = inside & ~before
            x0 = pts
            continue
        if before is None:
            raise ValueError(f"{path}: a late fibre is in from the first frame; no frame shows the bed before it")
        if woken is None:
            woken, fastest = np.zeros(nf, bool), np.zeros(nf)
        woken |= before & (fast > 0.0)
        fastest = np.maximum(fastest, fast)
        on = inside[owner]
        p, o = pts[on], owner[on]
        pairs = cKDTree(p).query_pairs(reach * d, output_type="ndarray")
        pairs = o[pairs]
        links.append(pairs[pairs[:, 0] != pairs[:, 1]])
    if woken is None:
        raise ValueError(f"{path}: no frame after the late fibres came in")
    shift = np.zeros(nf)
    np.maximum.at(shift, owner, np.linalg.norm(pts - x0, axis=1))  # the last frame against the one before
    # the island: components of the graph of woken, striking and already-awake fibres near each other
    node = woken | awake0
    node[late] = True
    e = np.concatenate(links) if links else np.zeros((0, 2), int)
    e = e[node[e[:, 0]] & node[e[:, 1]]]
    g = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(nf, nf))
    _, comp = connected_components(g, directed=False)
    struck = np.unique(comp[late | awake0])
    unreached = woken & ~np.isin(comp, struck)
    return {"bed_fibres": len(bed), "asleep_before": int(before[bed].sum()), "woken": int(woken[bed].sum()),
            "unreached": int(unreached.sum()),
            "moved": {float(s): int((fastest[bed] > s).sum()) for s in speeds},
            "shifted": {float(s): int((shift[bed] > s * d).sum()) for s in shifts}}
