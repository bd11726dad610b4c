"""The pour's progress bar in simulated time, the same for both engines."""
from __future__ import annotations


def pour_bar(name: str, timestep: float, max_steps: int, first_step: int = 0):
    """(bar, callback): call ``callback(step, t, ke_per_fibre, vmax, overlap_over_d)`` at each check;
    close the bar at the end."""
    from tqdm import tqdm

    bar = tqdm(total=max_steps * timestep, initial=first_step * timestep, unit="s(sim)", desc=f"pour {name}",
               leave=False,
               bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.3f}/{total:.3f} s [{elapsed}<{remaining}] {postfix}")

    def progress(step, t, ke, vmax, ov):
        bar.update(max(0.0, min(t, bar.total) - bar.n))
        bar.set_postfix_str(f"ke/fibre {ke:.2e} J, vmax {vmax:.2e} m/s, overlap {ov:.3f} d")

    return bar, progress
