"""Segment and spherocylinder geometry, vectorised with numpy. Shared by the analysis (is a point
inside a fibre?) and the reference engine (contacts between spherocylinders). SI units.

A spherocylinder is the set of points within radius r of its axis segment [a, b].
"""
from __future__ import annotations

import numpy as np

EPS = 1e-15


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance from points p to segments [a, b] (broadcast over the leading axes) and the
    parameter t in [0, 1] of the closest point a + t (b - a)."""
    ab = b - a
    L2 = np.einsum("...i,...i->...", ab, ab)
    t = np.einsum("...i,...i->...", p - a, ab) / np.maximum(L2, EPS)
    t = np.clip(t, 0.0, 1.0)
    c = a + t[..., None] * ab
    return np.linalg.norm(p - c, axis=-1), t


def segment_segment_closest(p1, q1, p2, q2):
    """Closest points of segments [p1, q1] and [p2, q2], broadcast over leading axes.

    Returns (s, t, c1, c2, dist): c1 = p1 + s (q1 - p1), c2 = p2 + t (q2 - p2). Parallel and
    degenerate segments are handled exactly: among the closest pairs the one nearest p1 is taken
    (after Ericson, Real-Time Collision Detection, 5.1.9, written for arrays).
    """
    p1, q1, p2, q2 = (np.asarray(v, float) for v in (p1, q1, p2, q2))
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a = np.einsum("...i,...i->...", d1, d1)
    e = np.einsum("...i,...i->...", d2, d2)
    f = np.einsum("...i,...i->...", d2, r)
    c = np.einsum("...i,...i->...", d1, r)
    b = np.einsum("...i,...i->...", d1, d2)
    a, e, f, c, b = np.broadcast_arrays(a, e, f, c, b)
    denom = a * e - b * b
    # general case: s from the unconstrained minimum, clamped; parallel (denom ~ 0): s = 0
    par = denom <= 1e-12 * np.maximum(a * e, EPS)
    s = np.where(par, 0.0, np.clip((b * f - c * e) / np.where(par, 1.0, denom), 0.0, 1.0))
    s = np.where(a <= EPS, 0.0, s)
    # t for that s, then re-clamp s for the clamped t
    t = np.where(e <= EPS, 0.0, (b * s + f) / np.maximum(e, EPS))
    t_lo, t_hi = t < 0.0, t > 1.0
    t = np.clip(t, 0.0, 1.0)
    s_new = np.where(t_lo, -c / np.maximum(a, EPS), np.where(t_hi, (b - c) / np.maximum(a, EPS), s))
    s = np.where(a <= EPS, 0.0, np.clip(s_new, 0.0, 1.0))
    # degenerate first segment: t from p1 alone
    t = np.where(a <= EPS, np.clip(np.where(e <= EPS, 0.0, f / np.maximum(e, EPS)), 0.0, 1.0), t)
    c1 = p1 + s[..., None] * d1
    c2 = p2 + t[..., None] * d2
    return s, t, c1, c2, np.linalg.norm(c1 - c2, axis=-1)


def unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, float)
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), EPS)


def angle_to_horizontal(u: np.ndarray) -> np.ndarray:
    """Angle (rad, 0..pi/2) between axis directions u and the horizontal plane."""
    u = unit(u)
    return np.arcsin(np.clip(np.abs(u[..., 2]), 0.0, 1.0))


def spherocylinder_volume(r: float, axis_length: float) -> float:
    return np.pi * r * r * axis_length + 4.0 / 3.0 * np.pi * r**3
