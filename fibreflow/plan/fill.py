"""Initial state of a pour: fibres nearly vertical, in layers above the floor, none touching
another or the wall, reproducible from the seed. A scene that cannot be placed is refused with
the numbers, before LAMMPS starts."""
from __future__ import annotations

import math

import numpy as np

from ..scene import Scene, SceneError
from .fibre import fibre_spec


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
    """Where the fibres wait and how they are released.

    The fibres come in layers: vertical (with a small random tilt) on a hexagonal grid in the vessel's
    cross-section, pitch at least ``pour.pitch`` fibre lengths. Layer 1 starts ``pour.drop_height``
    fibre lengths above the floor; the others wait, parked one above another over the vessel's top
    (not integrated, no gravity, no contact with anything), and each is moved down to just above the
    bed when the layer before has landed. So every fibre meets the bed at about the same speed,
    sqrt(u0^2 + 2 g h), as in the paper's stream, without a long free fall.
    """
    v, p = scene["vessel"], scene["pour"]
    spec = fibre_spec(scene)
    d, L = spec.d, spec.length
    R = v["diameter"] / 2.0
    tilt = math.radians(p["tilt_deg"])
    sway = (L - d) * math.sin(tilt)  # how far a tilted fibre's top end can lean out
    # centre-to-centre: never touching whatever the tilts, and at least pour.pitch fibre lengths, so
    # that a fibre landing on its end has room to fall over instead of standing in a dense forest
    pitch = max(d * 1.5 + sway, p["pitch"] * L)
    room = R - d / 2.0 - sway / 2.0 - 0.25 * d  # centres this far from the axis stay off the wall
    pts = _grid(room, pitch) if room > 0 else np.zeros((0, 2))
    per_layer = len(pts)
    layers = math.ceil(p["count"] / per_layer) if per_layer else 0
    layer_h = L + 2.0 * d  # parked layers: one above another, 2 d apart
    drop = p["drop_height"] * L
    park0 = v["height"] + 2.0 * d  # the lowest parked layer's bottom
    top = park0 + max(layers - 1, 0) * layer_h + L + 2.0 * d
    return {"pts": pts, "per_layer": per_layer, "layers": layers, "layer_h": layer_h, "L": L, "R": R,
            "tilt": tilt, "drop": drop, "park0": park0, "top": top, "pitch": pitch}


# the vessel must hold the bed even at a loose packing fraction of this much
LOOSEST_BED = 0.1


def check_pour(scene: Scene) -> None:
    v, p = scene["vessel"], scene["pour"]
    spec = fibre_spec(scene)
    d = spec.d
    if v["diameter"] < 2 * d:
        raise SceneError(f"vessel.diameter = {v['diameter']!r}: narrower than two fibre diameters "
                         f"(2 d = {2 * d:g} m); allowed: > {2 * d:g}")
    lay = layout(scene)
    if lay["per_layer"] == 0:
        raise SceneError(f"vessel.diameter = {v['diameter']!r}: not one vertical fibre fits in the cross-section "
                         f"with tilt {p['tilt_deg']:g} deg; allowed: a wider vessel or a smaller pour.tilt_deg")
    vol = p["count"] * spec.body.volume
    bed = vol / (LOOSEST_BED * math.pi * lay["R"] ** 2)
    need = bed + lay["drop"] + lay["L"] + d
    if need > v["height"]:
        raise SceneError(
            f"pour.count = {p['count']}: {vol:.3g} m^3 of fibre makes a bed up to {bed:.3g} m high (packing "
            f"fraction {LOOSEST_BED}) and the last layer is released {lay['drop'] + lay['L']:.3g} m above it, "
            f"{need:.3g} m in all, above vessel.height = {v['height']:g} m; allowed: "
            f"count <= {int(p['count'] * (v['height'] - lay['drop'] - lay['L'] - d) / bed)} or a taller vessel"
        )


def place(scene: Scene, axis_length: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(first end-sphere centres, unit axes, initial velocities, layer index from 0) of every fibre
    whose axis is ``axis_length`` long: layer 0 at its release height, the others parked above the
    vessel."""
    rng = np.random.default_rng(scene.data[""]["seed"])
    p, d = scene["pour"], scene["fibre"]["diameter"]
    lay = layout(scene)
    n = p["count"]
    starts, axes, layer_of = [], [], []
    for layer in range(lay["layers"]):
        pts = lay["pts"][rng.permutation(lay["per_layer"])]
        z0 = lay["drop"] + d / 2 if layer == 0 else lay["park0"] + (layer - 1) * lay["layer_h"]
        for (x, y) in pts:
            if len(starts) == n:
                break
            th = lay["tilt"] * math.sqrt(rng.random())
            ph = rng.random() * 2 * math.pi
            u = np.array([math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph), math.cos(th)])
            # the lowest sphere centre of a tilted fibre sits at z0 + d/2
            centre = np.array([x, y, z0 + d / 2 + axis_length * u[2] / 2])
            starts.append(centre - u * axis_length / 2)
            axes.append(u)
            layer_of.append(layer)
    v = np.zeros((n, 3))
    v[:, :2] = rng.uniform(-1.0, 1.0, (n, 2)) * p["horizontal_speed"]
    v[:, 2] = -p["initial_speed"]
    return np.array(starts), np.array(axes), v, np.array(layer_of)
