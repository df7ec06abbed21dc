"""Results of a run (SCENES.md): history.csv, fields.h5 + fields.xdmf, run.json.

Everything is written as the run goes: a history row is flushed per converged step,
fields.h5 is opened in append mode, written and closed at every output step (through
PETSc's parallel HDF5 viewer), and fields.xdmf is rewritten to list exactly the steps
that fields.h5 holds.  An interrupted run therefore keeps every finished step readable.
"""
import csv
import json
import os
from pathlib import Path

import numpy as np
from petsc4py import PETSc

from ..geometry.mesh import DOFS_PER_NODE


class Output:
    def __init__(self, out_dir, assembler, probe_names, comm):
        self.dir = Path(out_dir)
        self.asm = assembler
        self.comm = comm
        self.rank = comm.getRank()
        self.steps_written = []          # (index in fields.h5, time, load factor)
        if self.rank == 0:
            self.dir.mkdir(parents=True, exist_ok=True)
            for f in ("history.csv", "fields.h5", "fields.xdmf", "run.json"):
                try:
                    (self.dir / f).unlink()
                except FileNotFoundError:
                    pass
            self._csv_file = open(self.dir / "history.csv", "w", newline="")
            self._csv = csv.writer(self._csv_file)
            self._csv.writerow(["step", "time", "load_factor", "iterations", *probe_names])
            self._csv_file.flush()
        comm.barrier()
        lo, hi = assembler.owned
        n_own = (hi - lo) // DOFS_PER_NODE
        N = assembler.model.num_nodes
        self.position = PETSc.Vec().createMPI((3 * n_own, 3 * N), bsize=3, comm=comm)
        self.position.setName("position")
        self.displacement = self.position.duplicate()
        self.displacement.setName("displacement")
        self.event = PETSc.Log.Event("ANCFOutput")

    def history_row(self, values):
        if self.rank == 0:
            self._csv.writerow([_fmt(v) for v in values])
            self._csv_file.flush()

    def fields(self, x, time, load_factor):
        self.event.begin()
        xa = x.getArray(readonly=True).reshape(-1, DOFS_PER_NODE)
        x0 = self.asm.X0.getArray(readonly=True).reshape(-1, DOFS_PER_NODE)
        self.position.setArray(xa[:, :3].ravel())
        self.displacement.setArray((xa[:, :3] - x0[:, :3]).ravel())
        k = len(self.steps_written)
        mode = PETSc.Viewer.FileMode.WRITE if k == 0 else PETSc.Viewer.FileMode.APPEND
        viewer = PETSc.ViewerHDF5().create(str(self.dir / "fields.h5"), mode=mode, comm=self.comm)
        viewer.pushTimestepping()
        viewer.setTimestep(k)
        viewer.view(self.position)
        viewer.view(self.displacement)
        viewer.popTimestepping()
        viewer.destroy()
        self.steps_written.append((k, time, load_factor))
        if self.rank == 0:
            self._write_xdmf()
        self.event.end()

    def _write_xdmf(self):
        model = self.asm.model
        nn = model.num_nodes
        conn = np.concatenate([m.elements for m in model.meshes.values()])
        nsteps = len(self.steps_written)
        conn_text = "\n".join(" ".join(map(str, row)) for row in conn)
        grids = []
        for k, t, lam in self.steps_written:
            def slab(name):
                return (f'<DataItem ItemType="HyperSlab" Dimensions="{nn} 3" Type="HyperSlab">'
                        f'<DataItem Dimensions="3 3" Format="XML">{k} 0 0 1 1 1 1 {nn} 3</DataItem>'
                        f'<DataItem Dimensions="{nsteps} {nn} 3" Format="HDF" NumberType="Float" Precision="8">'
                        f'fields.h5:/{name}</DataItem></DataItem>')
            grids.append(
                f'<Grid Name="step{k}" GridType="Uniform"><Time Value="{t!r}"/>'
                f'<Topology TopologyType="Quadrilateral" NumberOfElements="{len(conn)}">'
                f'<DataItem Reference="XML">/Xdmf/Domain/DataItem[@Name="connectivity"]</DataItem></Topology>'
                f'<Geometry GeometryType="XYZ">{slab("position")}</Geometry>'
                f'<Attribute Name="displacement" AttributeType="Vector" Center="Node">{slab("displacement")}</Attribute>'
                f'<Attribute Name="load_factor" AttributeType="Scalar" Center="Grid">'
                f'<DataItem Dimensions="1" Format="XML">{lam!r}</DataItem></Attribute>'
                f'</Grid>')
        text = ('<?xml version="1.0" ?>\n<Xdmf Version="3.0"><Domain>'
                f'<DataItem Name="connectivity" Dimensions="{len(conn)} 4" NumberType="Int" Format="XML">'
                f'{conn_text}</DataItem>'
                '<Grid Name="history" GridType="Collection" CollectionType="Temporal">'
                + "".join(grids) + "</Grid></Domain></Xdmf>\n")
        tmp = self.dir / "fields.xdmf.tmp"
        tmp.write_text(text)
        os.replace(tmp, self.dir / "fields.xdmf")

    def run_json(self, info):
        if self.rank == 0:
            tmp = self.dir / "run.json.tmp"
            tmp.write_text(json.dumps(info, indent=2, default=_json_default) + "\n")
            os.replace(tmp, self.dir / "run.json")

    def close(self):
        if self.rank == 0 and not self._csv_file.closed:
            self._csv_file.close()


def _fmt(v):
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return repr(float(v))


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)
