"""Initial state of a pour: fibres nearly vertical, in layers above the floor, none touching
another or the wall, reproducible from the seed. A scene that cannot be placed is refused with
the numbers, before LAMMPS starts."""
from __future__ import annotations

import math

import numpy as np

from .scene import Scene, SceneError


def _grid(radius: float, pitch: float) -> np.ndarray:
    """Hexagonal grid points (x, y) within ``radius`` of the axis."""
    pts = []
    n = int(radius / pitch) + 1
    for j in range(-2 * n, 2 * n + 1):
        y = j * pitch * math.sqrt(3) / 2
        off = 0.5 * pitch if j % 2 else 0.0
        for i in range(-n - 1, n + 2):
            x = i * pitch + off
            if x * x + y * y <= radius * radius:
                pts.append((x, y))
    return np.array(pts).reshape(-1, 2)


def layout(scene: Scene) -> dict:
    f, v, p = scene["fibre"], scene["vessel"], scene["pour"]
    d = f["diameter"]
    L = f["aspect_ratio"] * d
    R = v["diameter"] / 2.0
    tilt = math.radians(p["tilt_deg"])
    sway = (L - d) * math.sin(tilt)  # how far a tilted fibre's top end can lean out
    pitch = d * 1.5 + sway  # centre-to-centre: never touching, whatever the tilts
    room = R - d / 2.0 - sway / 2.0 - 0.25 * d  # centres this far from the axis stay off the wall
    pts = _grid(room, pitch) if room > 0 else np.zeros((0, 2))
    per_layer = len(pts)
    layers = math.ceil(p["count"] / per_layer) if per_layer else math.inf
    layer_h = L * (1.0 + p["layer_gap"])
    top = d + layers * layer_h
    return {"pts": pts, "per_layer": per_layer, "layers": layers, "layer_h": layer_h, "top": top, "L": L, "R": R,
            "tilt": tilt}


def check_pour(scene: Scene) -> None:
    f, v, p = scene["fibre"], scene["vessel"], scene["pour"]
    d = f["diameter"]
    if v["diameter"] < 2 * d:
        raise SceneError(f"vessel.diameter = {v['diameter']!r}: narrower than two fibre diameters "
                         f"(2 d = {2 * d:g} m); allowed: > {2 * d:g}")
    lay = layout(scene)
    if lay["per_layer"] == 0:
        raise SceneError(f"vessel.diameter = {v['diameter']!r}: not one vertical fibre fits in the cross-section "
                         f"with tilt {p['tilt_deg']:g} deg; allowed: a wider vessel or a smaller pour.tilt_deg")
    if lay["top"] > v["height"]:
        raise SceneError(
            f"pour.count = {p['count']}: {lay['per_layer']} fibres fit in one layer, so {lay['layers']} layers of "
            f"{lay['layer_h']:.3g} m reach z = {lay['top']:.3g} m, above vessel.height = {v['height']:g} m; "
            f"allowed: count <= {lay['per_layer'] * int((v['height'] - d) / lay['layer_h'])} or a taller vessel"
        )


def place(scene: Scene, axis_length: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(first-sphere centres, unit axes, initial velocities) of every fibre."""
    rng = np.random.default_rng(scene.data[""]["seed"])
    p, d = scene["pour"], scene["fibre"]["diameter"]
    lay = layout(scene)
    n = p["count"]
    starts, axes = [], []
    for layer in range(lay["layers"]):
        pts = lay["pts"][rng.permutation(lay["per_layer"])]
        z0 = d + layer * lay["layer_h"]
        for (x, y) in pts:
            if len(starts) == n:
                break
            th = lay["tilt"] * math.sqrt(rng.random())
            ph = rng.random() * 2 * math.pi
            u = np.array([math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph), math.cos(th)])
            centre = np.array([x, y, z0 + d / 2 + axis_length / 2])
            starts.append(centre - u * axis_length / 2)
            axes.append(u)
    v = np.zeros((n, 3))
    v[:, :2] = rng.uniform(-1.0, 1.0, (n, 2)) * p["horizontal_speed"]
    v[:, 2] = -p["initial_speed"]
    return np.array(starts), np.array(axes), v
