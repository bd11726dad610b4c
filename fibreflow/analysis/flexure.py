"""How far the fibres of one frame are bent: the angle at every joint between consecutive elements
(the paper's theta_b of Appendix A), so that a flexible bed can be told from a bed of straight
fibres."""
from __future__ import annotations

import numpy as np

from ..geometry import unit
from .fibres import FibreFrame

BIN_DEG = 1.0
BENT_DEG = 5.0  # a joint bent more than this counts as bent (the share reported)


def element_axes(ff: FibreFrame) -> np.ndarray:
    """Unit axis of every element of every fibre, first to last of its spheres (a reference-engine
    element: its two end points), shape (fibres, n_elem, 3) in fibre-id order. A beam chain's
    elements are its notional thirds or fifths, as for the orientation's central element."""
    key = ff.fibre.astype(np.int64) * (ff.n_elem + 1) + ff.elem  # spheres come sorted by fibre, id
    first = np.r_[True, key[1:] != key[:-1]]
    last = np.r_[key[1:] != key[:-1], True]
    n_f = len(ff.fibre_ids)
    if first.sum() != n_f * ff.n_elem:
        raise ValueError(f"{first.sum()} elements in {n_f} fibres of {ff.n_elem} elements each")
    return unit(ff.x[last] - ff.x[first]).reshape(n_f, ff.n_elem, 3)


def joint_bends(ff: FibreFrame) -> np.ndarray:
    """Bend angle at each joint, degrees, shape (fibres, n_elem - 1): the angle between the axes
    of the two elements it joins (0 for a straight fibre)."""
    if ff.n_elem < 2 or not len(ff.x):
        return np.zeros((len(ff.fibre_ids), 0))
    ax = element_axes(ff)
    cos = np.clip(np.einsum("fji,fji->fj", ax[:, :-1], ax[:, 1:]), -1.0, 1.0)
    return np.degrees(np.arccos(cos))


def flexure(ff: FibreFrame) -> dict:
    """Every joint's bend (``joint_bends``), its distribution in 1-degree bins (a probability density
    per degree, 0 to 90 degrees; a joint beyond 90 is counted in the last bin), its mean and the
    share of joints bent more than ``BENT_DEG``. No joints (rigid fibres, one element): NaN."""
    bends = joint_bends(ff)
    flat = bends.ravel()
    edges = np.arange(0.0, 90.0 + BIN_DEG, BIN_DEG)
    if not flat.size:
        return {"bend_deg": bends, "hist_edges_deg": edges, "hist_density": np.zeros(len(edges) - 1),
                "mean_bend_deg": float("nan"), "share_bent": float("nan"), "n_joints": 0}
    hist, _ = np.histogram(np.minimum(flat, edges[-1] - 1e-9), bins=edges, density=True)
    return {"bend_deg": bends, "hist_edges_deg": edges, "hist_density": hist,
            "mean_bend_deg": float(flat.mean()), "share_bent": float(np.mean(flat > BENT_DEG)),
            "n_joints": int(flat.size)}
