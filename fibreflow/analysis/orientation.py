"""Orientation of the fibres (the paper's Figs 10 and 16) and their contacts, in one frame."""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..geometry import angle_to_horizontal
from .fibres import FibreFrame

BIN_DEG = 5.0


def orientation(ff: FibreFrame) -> dict:
    """Angle of each fibre's central element to the horizontal, its distribution in 5-degree bins
    (a probability density per degree), the order parameter S = <P2(cos phi)> about the vertical
    (phi the angle to vertical: 0 isotropic, -0.5 all horizontal, 1 all vertical), the orientation
    tensor <u u>, the share within 30 degrees of the horizontal (isotropic: 1/2), and end-to-end over
    contour length."""
    u = ff.central_axes()
    ang = np.degrees(angle_to_horizontal(u))
    edges = np.arange(0.0, 90.0 + BIN_DEG, BIN_DEG)
    hist, _ = np.histogram(ang, bins=edges, density=True)
    cos_phi = np.abs(u[:, 2])
    S = float(np.mean(1.5 * cos_phi**2 - 0.5)) if len(u) else float("nan")
    Q = np.einsum("ni,nj->ij", u, u) / max(len(u), 1)
    ee = np.linalg.norm(ff.end_to_end(), axis=1) / np.maximum(ff.contour_length(), 1e-15)
    return {"angles_deg": ang, "hist_edges_deg": edges, "hist_density": hist, "s2": S,
            "orientation_tensor": Q, "mean_angle_deg": float(ang.mean()) if len(ang) else float("nan"),
            # the paper's "near horizontal": the share of central elements within 30 degrees of it
            "share_within_30_deg": float(np.mean(ang < 30.0)) if len(ang) else float("nan"),
            "end_to_end_over_contour": ee}


def touching(ff: FibreFrame, gap: float) -> np.ndarray:
    """(fibre id, fibre id) of every pair of fibres whose solid surfaces (segments of radius d/2) are
    closer than gap d, i.e. axis segments closer than (1 + gap) d; each pair once. The same test for
    sphere chains and for spherocylinder elements."""
    from ..geometry import segment_segment_closest

    if len(ff.x) == 0:
        return np.zeros((0, 2), int)
    a, b, f = ff.segments()
    cut = ff.d * (1.0 + gap)
    mid = 0.5 * (a + b)
    half = 0.5 * np.linalg.norm(b - a, axis=1)
    # candidates: midpoints closer than both half lengths plus the cut-off, then the exact distance
    pairs = cKDTree(mid).query_pairs(2 * float(half.max(initial=0.0)) + cut, output_type="ndarray")
    pairs = pairs[f[pairs[:, 0]] != f[pairs[:, 1]]]
    if len(pairs):
        dist = segment_segment_closest(a[pairs[:, 0]], b[pairs[:, 0]], a[pairs[:, 1]], b[pairs[:, 1]])[4]
        pairs = pairs[dist < cut]
    return np.unique(np.sort(np.column_stack([f[pairs[:, 0]], f[pairs[:, 1]]]), axis=1), axis=0)


def contacts_per_fibre(ff: FibreFrame, gap: float) -> float:
    """Mean number of other fibres a fibre touches (``touching``)."""
    if len(ff.x) == 0:
        return float("nan")
    return float(2.0 * len(touching(ff, gap)) / len(ff.fibre_ids))
