"""Initial state of a pour: fibres nearly vertical, in layers above the floor, none touching
another or the wall, reproducible from the seed. A scene that cannot be placed is refused with
the numbers, before LAMMPS starts."""
from __future__ import annotations

import math

import numpy as np

from ..scene import Scene, SceneError, tilt_deg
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
    tilt = math.radians(tilt_deg(p))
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
    from ..analysis.budget import check_analysis

    v, p = scene["vessel"], scene["pour"]
    spec = fibre_spec(scene)
    check_analysis(scene, spec.body.volume)
    d = spec.d
    if v["diameter"] < 2 * d:
        raise SceneError(f"vessel.diameter = {v['diameter']!r}: narrower than two fibre diameters "
                         f"(2 d = {2 * d:g} m); allowed: > {2 * d:g}")
    if p["fill"] != "layers":
        check_fits(scene)
        if p["fill"] == "column":
            column_plan(scene)  # refuses a column that does not fit
    lay = layout(scene)
    if p["fill"] == "layers" and lay["per_layer"] == 0:
        raise SceneError(f"vessel.diameter = {v['diameter']!r}: not one vertical fibre fits in the cross-section "
                         f"with tilt {tilt_deg(p):g} deg; allowed: a wider vessel or a smaller pour.tilt_deg")
    vol = p["count"] * spec.body.volume
    bed = vol / (LOOSEST_BED * math.pi * lay["R"] ** 2)
    above = lay["drop"] + lay["L"] + d  # where the last fibre is let go, above the bed
    if bed + above > v["height"]:
        one = spec.body.volume / (LOOSEST_BED * math.pi * lay["R"] ** 2)
        fit = int((v["height"] - above) / one)
        raise SceneError(
            f"pour.count = {p['count']}: {vol:.3g} m^3 of fibre makes a bed up to {bed:.3g} m high (packing "
            f"fraction {LOOSEST_BED}) and the last fibre is let go {above:.3g} m above it, "
            f"{bed + above:.3g} m in all, above vessel.height = {v['height']:g} m; allowed: "
            + (f"count <= {fit} or a taller vessel" if fit >= 1 else
               f"a vessel taller than {above + one:.3g} m (one fibre and its drop do not fit)"))
    if p["fill"] == "stream":
        duration, late = stream_duration(p, lay["R"]), p["late_delay"]
        # (a run that says it knows, run.allow_partial_fill, may stop before the last arrival)
        if duration >= scene["run"]["max_time"] and not scene["run"]["allow_partial_fill"]:
            least = p["count"] / max(scene["run"]["max_time"] - late, 1e-300) / (math.pi * lay["R"] ** 2)
            raise SceneError(f"pour.arrival_rate = {p['arrival_rate']!r}: {p['count']} fibres arrive over "
                             f"{duration:.3g} s" + (f" (pour.late_delay = {late:g} s of it)" if late else "")
                             + f", not before run.max_time = {scene['run']['max_time']:g} s; allowed: "
                             + (f"arrival_rate > {least:.3g} or " if late < scene["run"]["max_time"] else "")
                             + "a longer max_time (or run.allow_partial_fill = true)")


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


# ---------------------------------------------------------------- stream and column
def cone_axes(rng: np.random.Generator, n: int, tilt: float) -> np.ndarray:
    """n unit axes, directions uniform over the cone of half-angle ``tilt`` about +z (90 degrees:
    every direction; a fibre's two ends are alike, so a hemisphere is all of them)."""
    cos_t = 1.0 - rng.random(n) * (1.0 - math.cos(tilt))
    sin_t = np.sqrt(np.maximum(0.0, 1.0 - cos_t * cos_t))
    ph = rng.random(n) * 2 * math.pi
    return np.column_stack([sin_t * np.cos(ph), sin_t * np.sin(ph), cos_t])


def _room(R: float, d: float, axis_length: float, axes: np.ndarray) -> np.ndarray:
    """How far from the vessel's axis each fibre's centre may be, its ends and caps inside the wall."""
    return R - d / 2.0 - 0.25 * d - 0.5 * axis_length * np.hypot(axes[:, 0], axes[:, 1])


def check_fits(scene: Scene) -> None:
    """A fibre tilted as far as the scene allows must fit the vessel's cross-section."""
    p, spec = scene["pour"], fibre_spec(scene)
    R = scene["vessel"]["diameter"] / 2.0
    t = math.radians(tilt_deg(p))
    if _room(R, spec.d, spec.axis_length, np.array([[math.sin(t), 0.0, math.cos(t)]]))[0] <= 0:
        widest = 2 * (spec.d / 2 + 0.25 * spec.d + 0.5 * spec.axis_length * math.sin(math.radians(tilt_deg(p))))
        most = math.degrees(math.asin(min(1.0, max(0.0, (R - 0.75 * spec.d) / (0.5 * spec.axis_length)))))
        raise SceneError(f"pour.tilt_deg = {tilt_deg(p)!r}: a fibre tilted that far is {widest:.3g} m wide, wider "
                         f"than the vessel (vessel.diameter = {scene['vessel']['diameter']!r}); allowed: tilt_deg < "
                         f"{most:.3g} or a wider vessel")


def stream_plan(scene: Scene) -> dict:
    """The stream (pour.fill = "stream"): fibre i arrives at i / (arrival_rate x area), at a place
    of the cross-section (pour.pattern), with an axis in the cone of pour.tilt_deg and the initial
    velocity; where it is let go (drop_height above the bed under it) is decided when it arrives
    (plan.feed). Returns the centres' x, y, the axes, velocities and arrival times."""
    p, spec = scene["pour"], fibre_spec(scene)
    R = scene["vessel"]["diameter"] / 2.0
    n = p["count"]
    rng = np.random.default_rng(scene.data[""]["seed"])
    axes = cone_axes(rng, n, math.radians(tilt_deg(p)))
    room = _room(R, spec.d, spec.axis_length, axes)
    if p["pattern"] == "random":
        r = room * np.sqrt(rng.random(n))
        ph = rng.random(n) * 2 * math.pi
        xy = np.column_stack([r * np.cos(ph), r * np.sin(ph)])
    else:  # the sites of a hexagonal grid inside the narrowest room, each round in a new order
        sites = _grid(float(room.min()), p["pitch"] * spec.length)
        if len(sites) == 0:
            raise SceneError(f"pour.pitch = {p['pitch']!r}: no site of the grid fits the vessel; allowed: a smaller "
                             "pitch or pour.pattern = 'random'")
        rounds = math.ceil(n / len(sites))
        xy = np.concatenate([sites[rng.permutation(len(sites))] for _ in range(rounds)])[:n]
    v = np.zeros((n, 3))
    v[:, :2] = rng.uniform(-1.0, 1.0, (n, 2)) * p["horizontal_speed"]
    v[:, 2] = -p["initial_speed"]
    rate = p["arrival_rate"] * math.pi * R * R  # fibres per second
    arrival = np.arange(n) / rate
    arrival[n - p["late_count"]:] += p["late_delay"]  # none late: an empty slice
    return {"xy": xy, "axes": axes, "v": v, "arrival": arrival, "duration": stream_duration(p, R), "rate": rate}


def stream_duration(p: dict, R: float) -> float:
    """How long the stream takes to bring every fibre of [pour] into a vessel of radius R, s (a
    late_delay is refused without late_count, and the other way round: scene.check_consistency)."""
    return p["count"] / (p["arrival_rate"] * math.pi * R * R) + p["late_delay"]


def column_plan(scene: Scene) -> dict:
    """The paper's column (pour.fill = "column"): fibre i starts pour.column_spacing x i fibre lengths
    above the lowest (whose lowest point is drop_height above the floor), on the sites of a
    hexagonal grid of pour.pitch taken in turn, every fibre in the cone of pour.tilt_deg, all falling
    from the start at the initial velocity. Fibres on one site are a whole fibre apart; with
    pour.ballistic the sites are also far enough apart that two fibres drifting at the random
    horizontal speeds cannot meet in their fall (a fibre waiting outside the simulation must not).
    Returns each fibre's first end-sphere centre, axis and velocity at t = 0."""
    p, spec, v_ = scene["pour"], fibre_spec(scene), scene["vessel"]
    d, L, R = spec.d, spec.length, v_["diameter"] / 2.0
    n = p["count"]
    rng = np.random.default_rng(scene.data[""]["seed"])
    tilt = math.radians(tilt_deg(p))
    sway = spec.axis_length * math.sin(tilt)
    u0 = p["initial_speed"]
    dz = p["column_spacing"] * L
    z_top = p["drop_height"] * L + d + (n - 1) * dz + L
    t_fall = (-u0 + math.sqrt(u0 * u0 + 2 * 9.81 * z_top)) / 9.81  # the longest fall
    drift = 2 * math.sqrt(2) * p["horizontal_speed"] * t_fall if p["ballistic"] else 0.0
    pitch = max(1.5 * d + sway + drift, p["pitch"] * L)
    room = R - d / 2.0 - sway / 2.0 - 0.25 * d
    sites = _grid(room, pitch) if room > 0 else np.zeros((0, 2))
    if len(sites) == 0:
        raise SceneError(f"pour.pitch = {p['pitch']!r}: no site of the column's grid (pitch {pitch:.3g} m) fits the "
                         f"vessel; allowed: a smaller pitch, tilt or horizontal_speed, or a wider vessel")
    # fibres of one site a fibre's length apart, and (waiting outside the simulation) more than the
    # entry gap, or the one behind would enter with the one ahead, the whole column at once
    least = (L + d + (p["entry_gap"] * d * 1.01 if p["ballistic"] else 0.0)) / (len(sites) * L)
    if n > len(sites) and p["column_spacing"] < least:
        raise SceneError(f"pour.column_spacing = {p['column_spacing']!r}: the column's {len(sites)} sites (pitch "
                         f"{pitch:.3g} m) would put two fibres of one site closer than a fibre's length"
                         + (" and the entry gap" if p["ballistic"] else "") + f"; allowed: >= {least:.4g}")
    if z_top > v_["height"]:
        raise SceneError(f"pour.count = {n}: the column ({n} fibres {dz:.3g} m apart, pour.column_spacing = "
                         f"{p['column_spacing']!r}) reaches {z_top:.3g} m, above vessel.height = {v_['height']:g} m; "
                         "allowed: a smaller column_spacing or count, or a taller vessel")
    order = sites[rng.permutation(len(sites))]
    axes = cone_axes(rng, n, tilt)
    xy = order[np.arange(n) % len(sites)]
    low = p["drop_height"] * L + d + np.arange(n) * dz  # each fibre's lowest end-sphere centre
    centres = np.column_stack([xy, low + spec.axis_length * axes[:, 2] / 2])
    starts = centres - axes * spec.axis_length / 2
    v = np.zeros((n, 3))
    v[:, :2] = rng.uniform(-1.0, 1.0, (n, 2)) * p["horizontal_speed"]
    v[:, 2] = -u0
    return {"starts": starts, "axes": axes, "v": v, "top": z_top, "pitch": pitch, "sites": len(sites)}
