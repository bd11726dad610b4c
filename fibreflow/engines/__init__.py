"""The engines behind one small interface, each a module with

- ``check(scene)``: what the engine needs of a scene beyond its keys (raises SceneError);
- ``resumable(out, scene)``: the validated checkpoint of an interrupted pour of this scene in
  ``out``, or None;
- ``run(scene, out, ranks, resume)``: run it into the run directory ``out`` and return the summary
  it wrote (summary.json).

``fibreflow.run`` dispatches to them and analyses a pour afterwards, whichever engine ran it."""
from __future__ import annotations

import importlib

MODULES = {"lammps": "fibreflow.engines.lammps.driver", "reference": "fibreflow.engines.reference.run"}


def engine(name: str):
    """The interface module of engine ``name`` (imported only when asked for)."""
    return importlib.import_module(MODULES[name])
