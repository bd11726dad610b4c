"""How many of its own weights each contact of a rested bed carries (issue 37: the wake force of
run.sleep must sit above these, or a bed at rest wakes its sleepers under its own weight): the
reference engine's last checkpoint of a pour run directory, every pair in contact evaluated once
(the engine's own pair loop, its tangential history as saved), the force's size over the fibre's
weight; prints the quantiles.

    python benchmarks/contact_loads.py runs/out/sleep_bench/awake_s1 [...]
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def loads(run: Path) -> tuple[int, np.ndarray]:
    """(the checkpoint's step, each contact's force over the weight of one fibre)."""
    from fibreflow.engines.reference import kernels as kn
    from fibreflow.engines.reference.state import State

    ck = json.loads((run / "checkpoint.json").read_text())
    st = State.load(run / ck["file"])
    n = st.npairs
    fb, tb = np.zeros((2 * n, 3)), np.zeros((2 * n, 3))
    eb, ob = np.zeros(n), np.zeros(n)
    kn._pair_loop_ser(st.x, st.u, st.v, st.omega(), st.active, st.pairs, n, st.phist.copy(), st.prm, fb, tb, eb, ob,
                      np.zeros(st.n, np.uint8))
    n_elem = st.n // len(np.unique(st.fibre))
    weight = st.prm[kn.P_M] * n_elem * st.prm[kn.P_G]
    return st.step, np.linalg.norm(fb[0::2][ob > -0.5], axis=1) / weight


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", type=Path, nargs="+", help="reference-engine pour run directories with a checkpoint")
    a = ap.parse_args(argv)
    q = (0.5, 0.9, 0.99, 1.0)
    print("| run | step | contacts | median | 90% | 99% | largest |")
    print("|---|---|---|---|---|---|---|")
    for run in a.runs:
        step, f = loads(run)
        print(f"| {run} | {step} | {len(f)} | " + " | ".join(f"{v:.1f}" for v in np.quantile(f, q)) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
