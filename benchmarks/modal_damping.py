"""How a fibre's slow bending modes are damped (docs/model.md, "Modal damping"): the bend scene's
first mode measured on both engines and both LAMMPS models, against the bending dashpots' law
zeta = pi (c_b / Kb) / T, and the same law on a free fibre's first bending mode (computed).

    .venv/bin/python benchmarks/modal_damping.py [--periods 20] [--report FILE]

The shipped scenes `runs/bend_base_case.toml` (joints; LAMMPS and the reference engine) and
`runs/bend_beam.toml` (beam; LAMMPS), with `bend.periods` recorded periods. A free fibre: the
three-link chain's own eigenmodes with the model's Kb, element mass and inertia (joints), and
Euler-Bernoulli's free-free first mode (beam); no contact, no gravity. Some 20 s.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from _study import emit  # noqa: E402
from fibreflow import mechanics as mech  # noqa: E402
from fibreflow.engines.lammps.model import bending_dashpot_ratio, fibre_model  # noqa: E402
from fibreflow.engines.reference.model import ref_model  # noqa: E402
from fibreflow.run import run_scene  # noqa: E402
from fibreflow.scene import load_scene, resolve  # noqa: E402


def free_fibre(scene, model, c_over_kb: float) -> tuple[float, float]:
    """First bending mode of the free fibre, rad/s, and the damping the bonds give it."""
    f, lay = scene["fibre"], model.layout
    if model.kind == "joints":
        w = mech.free_link_chain_bending_omegas(lay.n_elem, lay.L_e, model.element.mass,
                                                model.element.i_transverse, model.bond_types[0]["kb"])[0]
    else:
        EI = f["young_modulus"] * mech.second_moment(lay.d)
        w = mech.free_beam_first_bending_omega(EI, f["density"] * mech.area(lay.d), lay.length)
    return float(w), mech.stiffness_proportional_damping(c_over_kb, 2 * np.pi / w)


def main() -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--periods", type=float, default=20.0)
    a.add_argument("--report")
    args = a.parse_args()
    cases = [("joints, LAMMPS", "bend_base_case", "lammps"), ("joints, reference engine", "bend_base_case", "reference"),
             ("beam (spheres d/2 apart), LAMMPS", "bend_beam", "lammps")]
    lines = [f"# Modal damping: the bend scene's first mode over {args.periods:g} periods, and a free fibre's", "",
             f"`benchmarks/modal_damping.py --periods {args.periods:g}`", "",
             "| model | c_b/Kb (s) | cantilever: period (s) | zeta measured | zeta theory | measured / theory - 1 "
             "| free fibre: omega_1 (rad/s) | zeta (computed) |", "|---|---|---|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as tmp:
        for label, name, engine in cases:
            raw = load_scene(ROOT / "runs" / f"{name}.toml").to_dict()
            raw["engine"] = engine
            raw["bend"]["periods"] = args.periods
            sc = resolve(raw)
            out = run_scene(sc, Path(tmp) / f"{name}_{engine}")
            model = fibre_model(sc)
            lammps_ck = bending_dashpot_ratio(model)
            j = ref_model(sc).joint if engine == "reference" else None
            ck = j["cb"] / j["kb"] if j else lammps_ck
            w, z = free_fibre(sc, model, lammps_ck)
            zm, se = out.get("damping_ratio_measured"), out.get("damping_ratio_se")
            meas = f"{zm:.3g} ± {se:.1g}" if zm is not None and se is not None else (
                f"{zm:.3g}" if zm is not None else f"not resolved: {out.get('damping_ratio_note')}")
            rel = out.get("damping_ratio_relative_error")
            lines.append(f"| {label} | {ck:.3g} | {out['period_measured']:.4g} | {meas} | "
                         f"{out['damping_ratio_theory']:.3g} | {'-' if rel is None else f'{rel:+.1%}'} | "
                         f"{w:.4g} | {z:.2g} |")
    lines += ["", "The free fibre's columns are computed, not measured (the LAMMPS model's bonds; the reference "
              "engine's joint is the same Appendix A joint)."]
    emit("\n".join(lines), args.report)


if __name__ == "__main__":
    main()
