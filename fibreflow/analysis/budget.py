"""What a pour's analysis will cost, before the pour runs: its sampling grids' points and memory,
from the bed's expected height (Parkhouse and Kelly's Vf = 2 ln(lambda) / lambda, the paper's
theory, for the packing). Light: no numba, no MDAnalysis, so `fibreflow validate` can ask."""
from __future__ import annotations

import math
import os

from ..scene import SceneError

#: grid points of the largest sampling grid (the larger cell, 0.75 H of radius R/2, and the profiles'
#: whole bed at twice the spacing, 1/8 of it) over pi R^2 H / h^3
LARGEST_GRID_SHARE = 0.75 * 0.25
BYTES_PER_POINT = 3  # the grid's mask, its occupancy and the selection of one from the other (bool)


def memory_bytes() -> int:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 8 * 2**30


def expected_bed_height(scene, fibre_volume: float) -> float:
    lam = scene["fibre"]["aspect_ratio"]
    vf = min(0.6, 2.0 * math.log(lam) / lam) if lam > 1.0 else 0.6
    R = scene["vessel"]["diameter"] / 2.0
    return scene["pour"]["count"] * fibre_volume / (vf * math.pi * R * R)


def analysis_bytes(scene, fibre_volume: float) -> float:
    """Peak memory of the largest sampling grid of the final bed, bytes (an estimate)."""
    R = scene["vessel"]["diameter"] / 2.0
    h = scene["analysis"]["grid_spacing"] * scene["fibre"]["aspect_ratio"] * scene["fibre"]["diameter"]
    H = expected_bed_height(scene, fibre_volume)
    return BYTES_PER_POINT * LARGEST_GRID_SHARE * math.pi * R * R * H / h**3


def check_analysis(scene, fibre_volume: float) -> None:
    """Refuse a sampling grid whose points would not fit in half of this machine's memory: the pour
    would run for hours, then its analysis fail."""
    need, have = analysis_bytes(scene, fibre_volume), memory_bytes()
    if need > 0.5 * have:
        g = scene["analysis"]["grid_spacing"]
        finest = g * (need / (0.5 * have)) ** (1.0 / 3.0)
        raise SceneError(f"analysis.grid_spacing = {g!r}: its sampling grid would take about {need / 2**30:.3g} GiB "
                         f"for this bed (expected {expected_bed_height(scene, fibre_volume):.3g} m deep), more than "
                         f"half of this machine's {have / 2**30:.3g} GiB; allowed here: grid_spacing >= {finest:.2g}")
