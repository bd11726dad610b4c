"""An MDAnalysis reader of fibreflow dumps (docs/files.md, "Dump columns").

MDAnalysis's LAMMPSDUMP reader splits every row in a Python loop, about 0.5 s for a 40,000-sphere
frame: most of a 1000-fibre analysis. This one is that reader with the rows of a frame parsed in C
through ``fibreflow.dumps.index`` and ``dumps.rows``, and gives the same Timestep: positions (float32,
moved to the box origin as MDAnalysis does), velocities, the extra columns in ``ts.data``, rows in id
order, ``ts.data["step"]`` and ``["time"]`` (the frame's TIME item, s; else step x dt). Its
topology parser, FibreDumpParser, passes over the UNITS and TIME items as that reader does."""
from __future__ import annotations

import mmap

import numpy as np
from MDAnalysis.coordinates.LAMMPS import DumpReader
from MDAnalysis.lib.util import store_init_arguments
from MDAnalysis.core.topology import Topology
from MDAnalysis.core.topologyattrs import Atomids, Atomtypes, Masses, Resids, Resnums, Segids
from MDAnalysis.topology.base import TopologyReaderBase

from .. import dumps


class FibreDumpParser(TopologyReaderBase):
    """The topology of a fibreflow dump from its first frame: atom ids and types, every fibre
    (``mol``) a residue, masses 1 (fibreflow never uses them), rows in id order as the reader
    gives them. Its own, not MDAnalysis's LAMMPSDUMP parser: that one passes no UNITS or TIME
    item, and before MDAnalysis 2.9 it made one residue of every atom."""
    format = "FIBREDUMP"

    def parse(self, **kwargs):
        import io

        text = dumps.first_frame_text(self.filename).splitlines()
        cols = text[8].split()[2:]
        data = np.loadtxt(io.StringIO("\n".join(text[9:])), ndmin=2) if len(text) > 9 else np.zeros((0, len(cols)))
        col = {c: data[:, i] for i, c in enumerate(cols)}
        order = np.argsort(col["id"], kind="stable")
        ids = col["id"][order].astype(np.int64)
        types = col["type"][order].astype(np.int64).astype(str).astype(object) if "type" in col \
            else np.full(len(ids), "1", dtype=object)
        mol = col["mol"][order].astype(np.int64) if "mol" in col else np.ones(len(ids), np.int64)
        resids, residx = np.unique(mol, return_inverse=True)
        return Topology(len(ids), len(resids), 1,
                        attrs=[Atomids(ids), Atomtypes(types), Masses(np.ones(len(ids)), guessed=True),
                               Resids(resids), Resnums(resids.copy()), Segids(np.array(["SYSTEM"], dtype=object))],
                        atom_resindex=residx)


class FibreDumpReader(DumpReader):
    format = "FIBREDUMP"

    @store_init_arguments
    def __init__(self, filename, additional_columns=None, frames=None, **kwargs):
        # every frame checked whole before any is read; ``frames``: the file's dumps.index, if the
        # caller has it already
        self._frames = dumps.index(filename) if frames is None else frames
        super().__init__(filename, additional_columns=additional_columns, **kwargs)

    @property
    def n_atoms(self):
        return self._frames[0].n

    @property
    def n_frames(self):
        return len(self._frames)

    def _map(self):
        self._file = open(self.filename, "rb")
        self._buf = mmap.mmap(self._file.fileno(), 0, access=mmap.ACCESS_READ)

    def _reopen(self):
        self.close()
        self._map()
        self.ts = self._Timestep(self.n_atoms, **self._ts_kwargs)
        self.ts.frame = -1

    # a parallel analysis sends the reader to its workers: everything but the open file, mapped
    # again there
    def __getstate__(self):
        return {k: v for k, v in self.__dict__.items() if k not in ("_file", "_buf")}

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._map()

    def close(self):
        if getattr(self, "_buf", None) is not None:
            self._buf.close()
            self._buf = None
        super().close()

    def _read_frame(self, frame):
        self.ts.frame = frame - 1  # _read_next_timestep adds the one
        return self._read_next_timestep()

    def _read_next_timestep(self):
        ts = self.ts
        ts.frame += 1
        if ts.frame >= len(self):
            raise EOFError
        fr = self._frames[ts.frame]
        if fr.n != self.n_atoms:
            raise ValueError(f"{self.filename}: the frame of step {fr.step} holds {fr.n} rows, the first "
                             f"{self.n_atoms}: MDAnalysis needs the same atoms in every frame")
        col = {c: i for i, c in enumerate(fr.columns)}
        if not all(c in col for c in "xyz"):
            raise ValueError(f"{self.filename}: no x y z columns (a fibreflow dump has them unscaled)")
        ts.data["step"] = fr.step
        ts.data["time"] = fr.time if fr.time is not None else fr.step * ts.dt  # the frame's own TIME item
        lo, hi = fr.box[:, 0], fr.box[:, 1]
        ts.dimensions = (*(hi - lo), 90.0, 90.0, 90.0)
        data = dumps.rows(self._buf, fr)
        if "id" in col:
            data = data[np.argsort(data[:, col["id"]])]
        ts.positions = data[:, [col[c] for c in "xyz"]]
        if all(c in col for c in ("vx", "vy", "vz")):
            ts.has_velocities = True
            ts.velocities = data[:, [col[c] for c in ("vx", "vy", "vz")]]
        if all(c in col for c in ("fx", "fy", "fz")):
            ts.has_forces = True
            ts.forces = data[:, [col[c] for c in ("fx", "fy", "fz")]]
        extra = self._additional_columns
        if extra is True:
            extra = [c for c in fr.columns if c not in self._parsable_columns]
        for key in extra or ():
            if key in col:
                ts.data[key] = data[:, col[key]].copy()
        ts.positions -= lo[None, :]  # MDAnalysis's convention: the box from the origin
        return ts
