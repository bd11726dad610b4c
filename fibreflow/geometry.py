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


# ---------------------------------------------------------------- compiled, one pair at a time
# The reference engine calls these inside its numba loops; vectors are 3-tuples (no allocation).
from ._numba import configure  # noqa: E402

configure()  # numba's cache and threads, before numba is imported
from numba import njit  # noqa: E402

PARALLEL_SIN2 = 1e-10  # sin^2 of the angle below which two segments are treated as parallel


@njit(cache=True)
def closest_params(p1, q1, p2, q2):
    """(s, t) of the closest points p1 + s (q1 - p1) and p2 + t (q2 - p2) of two segments.

    Parallel and near-parallel segments (sin^2 of their angle below PARALLEL_SIN2) that overlap
    along their common direction take the middle of the overlap: the line contact's centre, so a
    contact force there has the right lever arm, and the choice does not jump between the ends as
    the angle changes sign. Otherwise as Ericson, Real-Time Collision Detection, 5.1.9."""
    d1 = (q1[0] - p1[0], q1[1] - p1[1], q1[2] - p1[2])
    d2 = (q2[0] - p2[0], q2[1] - p2[1], q2[2] - p2[2])
    r = (p1[0] - p2[0], p1[1] - p2[1], p1[2] - p2[2])
    a = d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2]
    e = d2[0] * d2[0] + d2[1] * d2[1] + d2[2] * d2[2]
    f = d2[0] * r[0] + d2[1] * r[1] + d2[2] * r[2]
    if a <= EPS and e <= EPS:
        return 0.0, 0.0
    if a <= EPS:
        return 0.0, min(max(f / e, 0.0), 1.0)
    c = d1[0] * r[0] + d1[1] * r[1] + d1[2] * r[2]
    if e <= EPS:
        return min(max(-c / a, 0.0), 1.0), 0.0
    b = d1[0] * d2[0] + d1[1] * d2[1] + d1[2] * d2[2]
    denom = a * e - b * b
    if denom <= PARALLEL_SIN2 * a * e:
        # s of p2 and q2 projected on the first segment's line; their overlap with [0, 1]
        s0 = -c / a
        s1 = (b - c) / a
        lo, hi = min(s0, s1), max(s0, s1)
        lo, hi = max(lo, 0.0), min(hi, 1.0)
        if lo <= hi:
            s = 0.5 * (lo + hi)
        else:
            s = 0.0 if max(s0, s1) < 0.0 else 1.0
    else:
        s = min(max((b * f - c * e) / denom, 0.0), 1.0)
    t = (b * s + f) / e
    if t < 0.0:
        t = 0.0
        s = min(max(-c / a, 0.0), 1.0)
    elif t > 1.0:
        t = 1.0
        s = min(max((b - c) / a, 0.0), 1.0)
    return s, t


@njit(cache=True)
def contact_kind(s: float, t: float) -> int:
    """The paper's Section 2.3 cases from where the closest points lie: 0 cylinder-cylinder (both
    inside their segments), 1 cylinder-hemisphere (one at an end), 2 hemisphere-hemisphere."""
    ends = (s <= 0.0 or s >= 1.0) + (t <= 0.0 or t >= 1.0)
    return ends
