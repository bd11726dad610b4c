"""Which points of a regular grid lie inside a fibre: each segment marks the grid points of its
bounding box within radius r of it (a numba loop; a bed of 1000 fibres on a 10^6-point grid takes
a fraction of a second)."""
from __future__ import annotations

from .._numba import configure

configure()  # numba's cache and threads, before numba is imported
import numba  # noqa: E402
import numpy as np  # noqa: E402


@numba.njit(cache=True)
def _mark(a, b, r, origin, h, shape, out):
    r2 = r * r
    nx, ny, nz = shape[0], shape[1], shape[2]
    for s in range(a.shape[0]):
        ax, ay, az = a[s, 0], a[s, 1], a[s, 2]
        dx, dy, dz = b[s, 0] - ax, b[s, 1] - ay, b[s, 2] - az
        L2 = dx * dx + dy * dy + dz * dz
        lo = np.empty(3, np.int64)
        hi = np.empty(3, np.int64)
        for c in range(3):
            mn = min(a[s, c], b[s, c]) - r
            mx = max(a[s, c], b[s, c]) + r
            lo[c] = max(0, int(np.ceil((mn - origin[c]) / h)))
            hi[c] = min(shape[c] - 1, int(np.floor((mx - origin[c]) / h)))
        for i in range(lo[0], hi[0] + 1):
            px = origin[0] + i * h - ax
            for j in range(lo[1], hi[1] + 1):
                py = origin[1] + j * h - ay
                for k in range(lo[2], hi[2] + 1):
                    if out[i, j, k]:
                        continue
                    pz = origin[2] + k * h - az
                    t = (px * dx + py * dy + pz * dz) / L2 if L2 > 0 else 0.0
                    t = min(1.0, max(0.0, t))
                    ex, ey, ez = px - t * dx, py - t * dy, pz - t * dz
                    if ex * ex + ey * ey + ez * ez <= r2:
                        out[i, j, k] = True
    return out


def occupancy(a: np.ndarray, b: np.ndarray, r: float, origin: np.ndarray, h: float, shape) -> np.ndarray:
    """Boolean array of ``shape``: grid point origin + (i, j, k) h lies within r of a segment [a, b]."""
    out = np.zeros(tuple(int(n) for n in shape), dtype=np.bool_)
    if len(a) == 0 or out.size == 0:
        return out
    return _mark(np.ascontiguousarray(a, float), np.ascontiguousarray(b, float), float(r),
                 np.asarray(origin, float), float(h), np.asarray(shape, np.int64), out)


def cylinder_grid(radius: float, z0: float, z1: float, h: float, offset: np.ndarray):
    """A cubic grid of spacing h shifted by ``offset`` over the cylinder r < radius, z0 <= z < z1:
    (origin, shape, mask of the points inside the cylinder, point coordinates as three arrays)."""
    origin = np.array([-radius + offset[0] % h - h, -radius + offset[1] % h - h, z0 + offset[2] % h])
    n = np.array([int((radius - origin[0]) / h) + 1, int((radius - origin[1]) / h) + 1,
                  max(0, int(np.ceil((z1 - origin[2]) / h)))])
    x = origin[0] + h * np.arange(n[0])
    y = origin[1] + h * np.arange(n[1])
    z = origin[2] + h * np.arange(n[2])
    X, Y = np.meshgrid(x, y, indexing="ij")
    mask = np.broadcast_to((X * X + Y * Y < radius * radius)[:, :, None], tuple(n)) & (z < z1)[None, None, :]
    return origin, n, mask, (x, y, z)


def fraction_inside(a, b, r, radius, z0, z1, h, offset) -> tuple[float, int]:
    """Share of the grid points in the cylinder that lie inside a fibre, and their number."""
    origin, n, mask, _ = cylinder_grid(radius, z0, z1, h, offset)
    m = mask.sum()
    if m == 0:
        return float("nan"), 0
    occ = occupancy(a, b, r, origin, h, n)
    return float(occ[mask].sum() / m), int(m)
