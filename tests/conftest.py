import copy

import pytest

from fibreflow.scene import SCHEMA, resolve


def scene_dict(**over):
    """A minimal raw scene (all defaults) with section overrides: scene_dict(fibre={"n_elem": 5})."""
    raw = {"name": "t", "scene": "bend"}
    for k, v in over.items():
        if isinstance(v, dict):
            raw.setdefault(k, {}).update(v)
        else:
            raw[k] = v
    return raw


def make_scene(**over):
    return resolve(copy.deepcopy(scene_dict(**over)))


@pytest.fixture
def lammps_instance():
    from fibreflow.engines.lammps.lib import new_lammps

    lmp = new_lammps(["-log", "none", "-screen", "none", "-nocite"])
    yield lmp
    lmp.close()
