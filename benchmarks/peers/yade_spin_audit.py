"""Where the Yade peer's beds keep their energy (docs/bench.md, "Status of the Yade peer"): a few
fibres of a scene poured on Yade (the peer's own deck, yade_pour.py) three times, with friction
everywhere, with none between connections, and with none at the walls, printing over time the
nodes' kinetic energy of translation, of spin about the fibre's axis and of spin across it.

    .venv/bin/python benchmarks/peers/yade_spin_audit.py [SCENE.toml] [--count 10] [--max-time 1.5]
        [--out runs/out/yade_spin_audit]
"""
from __future__ import annotations

import argparse
import shutil
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import yade as peer  # noqa: E402  (benchmarks/peers/yade.py, beside this file)
from fibreflow.scene import load_scene, resolve  # noqa: E402

# spin_drag_time 0: the peer's deck as it was before the drag became its default
VARIANTS = {"friction everywhere": {"spin_drag_time": 0.0},
            "no friction between connections": {"conn_friction": 0.0, "spin_drag_time": 0.0},
            "no friction at the walls": {"wall_friction": 0.0, "spin_drag_time": 0.0},
            "a drag on spins across the axis (0.05 s)": {"spin_drag_time": 0.05},
            "a drag on spins across the axis (0.01 s)": {"spin_drag_time": 0.01},
            # the nodes' spin inertia x100 (a grid fibre's turn across its axis is its nodes' translations)
            "node spin inertia x100, no drag": {"spin_drag_time": 0.0, "node_inertia_scale": 100.0},
            # whether what the spins keep is the step's: the same time between checks, in twice the steps
            "the drag (0.01 s), half the step": lambda p: {"spin_drag_time": 0.01, "dt": p["dt"] / 2,
                                                          "check_steps": 2 * p["check_steps"]}}


def main() -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("scene", nargs="?", default=str(Path(__file__).parents[2] / "runs" / "table3_flexible_l20_fast.toml"))
    a.add_argument("--count", type=int, default=10)
    a.add_argument("--max-time", type=float, default=1.5)
    a.add_argument("--out", default="runs/out/yade_spin_audit")
    a.add_argument("--only", action="append", help="run this variant only (repeatable): " + "; ".join(VARIANTS))
    args = a.parse_args()
    variants = {k: v for k, v in VARIANTS.items() if not args.only or k in args.only}
    if not variants:
        raise SystemExit(f"--only {args.only}: allowed: {'; '.join(VARIANTS)}")
    if shutil.which("yade") is None:
        raise SystemExit("yade is not installed (apt-get install -y yade)")
    raw = load_scene(args.scene).to_dict()
    raw["pour"]["count"] = args.count
    raw["run"]["max_time"] = args.max_time
    p = peer.params(resolve(raw), 1, args.count)

    def one(item):
        label, over = item
        d = Path(args.out) / "".join(c if c.isalnum() else "_" for c in label)
        d.mkdir(parents=True, exist_ok=True)
        peer.run_deck(d, {**p, **(over(p) if callable(over) else over)})
        rows = [list(map(float, l.split()[1:])) for l in (d / "yade.out").read_text(errors="replace").splitlines()
                if l.startswith("AUDIT")]
        return label, rows

    with ThreadPoolExecutor(max_workers=len(variants)) as ex:
        results = list(ex.map(one, variants.items()))
    print(f"# The Yade peer's node energies ({Path(args.scene).name}, {args.count} fibres)\n")
    print("| variant | t (s) | fibres in | translation (J) | spin about the axis (J) | spin across the axis (J) |")
    print("|---|---|---|---|---|---|")
    for label, rows in results:
        for t, nf, kt, ax, ac in rows[::max(1, len(rows) // 6)] + rows[-1:]:
            print(f"| {label} | {t:.2f} | {nf:.0f} | {kt:.2e} | {ax:.2e} | {ac:.2e} |")


if __name__ == "__main__":
    main()
