"""fibreflow from Python: pour a small bed on the spherocylinder engine, read its results as numpy
arrays, and print what a notebook would plot (docs/api.md).

    python examples/api_quickstart.py [OUT_DIR] [--count N]
"""
import argparse

import numpy as np

import fibreflow as ff

p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
p.add_argument("out", nargs="?", default="runs/out/api_quickstart", help="the run directory")
p.add_argument("--count", type=int, default=100, help="fibres poured (default 100)")
a = p.parse_args()

# the paper's lambda = 10 fibres (3 elements) into the 0.21 m vessel, every other key the base case
scene = ff.load_scene({"name": "api_quickstart", "scene": "pour", "engine": "reference", "seed": 1,
                       "fibre": {"aspect_ratio": 10.0, "n_elem": 3},
                       "vessel": {"diameter": 0.21, "height": 2.0},
                       "pour": {"count": a.count}, "run": {"max_time": 10.0}})
summary = ff.run(scene, out=a.out, quiet=True)
print(f"{summary['status']} after {summary['simulated_time']:.2f} s simulated, {summary['steps']} steps")

res = ff.open_results(a.out)
print(res)
print(f"sensor cell {res.vf_sensor:.3f}, whole bed {res.vf_bed:.3f}, bed height {res.bed_height:.3f} m")
print(f"S = {res.s2:+.3f}; {np.mean(res.angles_deg < 30):.0%} of the fibres within 30 deg of horizontal")
print(f"joints bent {np.mean(res.joint_bend_deg):.2f} deg on average")
t, vf = res.series["time"], res.series["vf_bed"]
print("whole bed against time:", ", ".join(f"{x:.1f} s: {y:.3f}" for x, y in zip(t[::4], vf[::4])))
