"""Results of a run (docs/scenes_contract.md): history.csv, fields.h5 + fields.xdmf, run.json.

Everything is written as the run goes: a history row is flushed whole per converged step;
the field steps are published (Output.flush) at most every `output.flush_interval` seconds
of wall time (1 s; 0: at every field step), at every restart checkpoint and when the run
ends, stops or fails: they go (through PETSc's parallel HDF5 viewer) into a shadow copy of
fields.h5 that then replaces it by a rename, and fields.xdmf is rewritten to list the steps
that fields.h5 holds.  A run that stops or fails therefore keeps every finished step; one
killed at any moment (SIGKILL included) keeps every step published before, at most about
flush_interval seconds behind the kill, all readable.  (The publication costs ~3 ms: on
small fast runs, Sze §3.1, a publication per step was a third of the solve, issue "fast
stepping".)
"""
import csv
import json
import os
import shutil
import time
from pathlib import Path
from typing import Any, Optional, Sequence, Union

import numpy as np
from petsc4py import PETSc

from .write_guard import CapturedStderr, Reserve, describe, raise_if_any, silence_hdf5_error_stack

__all__ = ["check_resumable", "field_checksum_share", "field_problems", "field_step_checksums",
           "HEX_CORNERS", "history_rows", "Output", "recorded_checksums", "remove_checkpoints",
           "write_modes", "write_run_json", "write_table", "ANALYSIS_TABLES"]

# corners of a rigid body's box in VTK hexahedron order, in half edge lengths along e1, e2, e3
HEX_CORNERS = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1],
                        [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], float)

class Output:
    def __init__(self, out_dir: Union[str, Path], assembler: Any, probe_names: Sequence[str], comm: Any,
                 resume: Optional[dict[str, Any]] = None, flush_interval: float = 0.0,
                 velocities: bool = False) -> None:
        """resume: the state.json of a checkpoint (io/restart.py): keep the folder, cut
        history.csv back to the checkpoint's step and continue fields.h5 after its field
        steps (later ones, written before an interruption, are overwritten).
        flush_interval: seconds of wall time between two publications of fields.h5 (0:
        at every field step); velocities: the shells' nodal velocities ṙ are a field too
        (dynamics: fields(..., velocity=q̇))."""
        self.dir = Path(out_dir)
        self.asm = assembler
        self.comm = comm
        self.rank = comm.getRank()
        self.flush_interval = float(flush_interval)
        self.steps_written = []          # (index in fields.h5, time, load factor): published or queued
        self._published = 0              # how many of them fields.h5 holds
        self._pending: list[Any] = []               # (field step, saved Vecs) the shadow of fields.h5 lacks
        self._queued = 0                 # how many of those (the last ones) fields.h5 lacks too
        self._shadow_exists = self._fields_exist = False
        self._checksums = []             # rank 0: the checksum of each published field step (fields.xdmf)
        self._local_sums: list[Any] = []            # this rank's share of each queued step's checksum
        self.write_failure: Optional[str] = None        # rank 0: why history.csv could not be written (io/write_guard.py)
        self.capture = CapturedStderr(self.dir, self.rank)     # the C libraries' dumps of a failed write
        silence_hdf5_error_stack()
        self.reserve = Reserve(self.dir)                       # space for run.json after a disk fills
        self._last_flush = self._last_field = time.perf_counter()
        if resume is not None:
            self.steps_written = [tuple(s) for s in resume["steps_written"]]
            self._published = len(self.steps_written)       # a checkpoint publishes first
            if self.rank == 0:
                # checked by check_resumable before anything was written
                rows = history_rows(self.dir / "history.csv", ["step", "time", "load_factor", "iterations",
                                                                *probe_names], resume["step"])
                # cut back to the checkpoint's step through a renamed copy: a kill meanwhile
                # leaves the old file whole
                tmp = self.dir / "history.csv.tmp"
                with open(tmp, "w", newline="") as f:
                    csv.writer(f).writerows(rows)
                os.replace(tmp, self.dir / "history.csv")
                self._csv_file = open(self.dir / "history.csv", "a", newline="")
                self._csv = csv.writer(self._csv_file)
                shadow = self._recover_shadow()
                # checked by check_resumable (a folder of a version that recorded none: none)
                recorded = recorded_checksums(self.dir / "fields.xdmf")
                self._checksums = [recorded.get(k, "") for k in range(self._published)]
            else:
                shadow = None
            self._shadow_exists = self._fields_exist = comm.tompi4py().bcast(shadow, root=0)
        elif self.rank == 0:
            self.dir.mkdir(parents=True, exist_ok=True)
            for name in ("history.csv", "fields.h5", "fields.xdmf", "run.json", self.SHADOW, self.PREVIOUS,
                         "error.log", *ANALYSIS_TABLES):
                try:
                    (self.dir / name).unlink()
                except FileNotFoundError:
                    pass
            for rank_log in self.dir.glob("error.rank*.log"):
                rank_log.unlink(missing_ok=True)
            # an earlier run's checkpoints must never be taken for this run's (a torn newest
            # checkpoint falls back to the one before it)
            remove_checkpoints(self.dir)
            self._csv_file = open(self.dir / "history.csv", "w", newline="")
            self._csv = csv.writer(self._csv_file)
            self._csv.writerow(["step", "time", "load_factor", "iterations", *probe_names])
            self._csv_file.flush()
        if self.rank == 0:
            self.reserve.keep()
        comm.barrier()
        n0, n1 = assembler.layout.node_range
        n_own = n1 - n0
        N = assembler.model.num_nodes
        # positions of this rank's nodes (in-plane bodies: z = 0), gathered by one scatter:
        # a merged node (a periodic seam, a joined edge) reads its master's coordinates,
        # which another rank may own
        d = assembler.model.node_dof[n0:n1, :3]
        self._pos_present = d >= 0
        wanted = np.unique(d[self._pos_present])
        self._pos_index = np.where(self._pos_present, np.searchsorted(wanted, np.maximum(d, 0)), 0)
        self._pos_local = PETSc.Vec().createSeq(wanted.size, comm=PETSc.COMM_SELF)
        # petsc4py's stubs type the indices as a Sequence; it takes (and here gets) a NumPy array
        is_wanted = PETSc.IS().createGeneral(wanted.astype(PETSc.IntType), comm=PETSc.COMM_SELF)  # type: ignore[arg-type]
        self._pos_scatter = PETSc.Scatter().create(assembler.x, is_wanted, self._pos_local, None)
        self._pos_ref = self._gather_positions(assembler.X0)
        self.position = PETSc.Vec().createMPI((3 * n_own, 3 * N), bsize=3, comm=comm)
        self.position.setName("position")
        self.displacement = self.position.duplicate()
        self.displacement.setName("displacement")
        self.velocity: Optional[PETSc.Vec] = None
        if velocities:
            self.velocity = self.position.duplicate()
            self.velocity.setName("velocity")
        self.event = PETSc.Log.Event("ANCFOutput")
        self._setup_cell_fields()
        self._setup_boxes()

    def _gather_positions(self, x):
        """(n_own, 3) positions of this rank's nodes in the coordinates x (collective)."""
        self._pos_scatter.scatter(x, self._pos_local, PETSc.InsertMode.INSERT_VALUES, PETSc.ScatterMode.FORWARD)
        vals = self._pos_local.getArray(readonly=True)
        return np.where(self._pos_present, vals[self._pos_index] if vals.size else 0.0, 0.0)

    def _setup_boxes(self):
        """Rigid bodies are drawn as boxes (model.RigidBody.box) whose 8 corners follow the
        natural coordinates: corner = r + Σ_k c_k a_k / 2 e_k.  The last rank owns the rigid
        coordinates and writes the corners (datasets rigid_position, rigid_displacement)."""
        rbs = self.asm.model.rigid_bodies
        self.boxes = [k for k, rb in enumerate(rbs) if rb.box is not None]
        if not self.boxes:
            return
        n = 24 * len(self.boxes)
        last = self.rank == self.comm.getSize() - 1
        self.box_position = PETSc.Vec().createMPI((n if last else 0, n), bsize=3, comm=self.comm)
        self.box_position.setName("rigid_position")
        self.box_displacement = self.box_position.duplicate()
        self.box_displacement.setName("rigid_displacement")
        self._box_offsets = np.stack([0.5 * HEX_CORNERS * rbs[k].box for k in self.boxes])   # (nb, 8, 3)
        if last:
            self._box_local = self.asm.rigid_local[self.boxes]
            self._box_ref = self._box_corners(self.asm.X0.getArray(readonly=True))

    def _box_corners(self, xa):
        q = xa[self._box_local]                                  # (nb, 12): r, e1, e2, e3
        return q[:, None, :3] + np.einsum("bck,bkj->bcj", self._box_offsets, q[:, 3:].reshape(-1, 3, 3))

    def _setup_cell_fields(self):
        """Effective plastic strain per element: per layer (max over in-plane points) and
        the through-thickness maximum, in the global element order (blocks in scene order,
        elements in mesh order), whatever the rank count: each rank sets its own elements'
        values by their global index, so 1, 2 or 3 ranks (and a restart on another count)
        write the same datasets."""
        asm, comm = self.asm, self.comm
        self.layers = max([lb.section.z.size for lb in asm.blocks if lb.section.layered] or [0])
        if not self.layers:
            return
        offsets = np.cumsum([0] + [len(b.dofs) for b in asm.model.blocks])
        self._cells = np.concatenate([offsets[k] + np.arange(*r)
                                      for k, r in enumerate(asm.layout.element_ranges)]).astype(PETSc.IntType)
        ne = int(offsets[-1])
        self.eps_p_layers = PETSc.Vec().createMPI((PETSc.DECIDE, ne * self.layers), bsize=self.layers, comm=comm)
        self.eps_p_layers.setName("eps_p_layers")
        self.eps_p_max = PETSc.Vec().createMPI((PETSc.DECIDE, ne), comm=comm)
        self.eps_p_max.setName("eps_p_max")

    def _fill_cell_fields(self):
        vals = np.zeros((sum(lb.num_elements for lb in self.asm.blocks), self.layers))
        row = 0
        for lb in self.asm.blocks:
            if lb.section.layered:
                v = lb.section.plastic_strain_layers()
                vals[row:row + lb.num_elements, :v.shape[1]] = v
            row += lb.num_elements
        self.eps_p_layers.setValuesBlocked(self._cells, vals.ravel(), PETSc.InsertMode.INSERT_VALUES)
        self.eps_p_max.setValues(self._cells, vals.max(axis=1) if vals.size else vals.ravel(),
                                 PETSc.InsertMode.INSERT_VALUES)
        for v in (self.eps_p_layers, self.eps_p_max):
            v.assemblyBegin()
            v.assemblyEnd()

    def history_row(self, values: Sequence[float]) -> None:
        """One row (rank 0); a failed write is noted (write_failure) and the run stops after
        the step on every rank (observers.Interrupt asks)."""
        if self.rank == 0 and self.write_failure is None:
            try:
                self._csv.writerow([_fmt(v) for v in values])
                self._csv_file.flush()
            except OSError as err:
                self.write_failure = describe(self.dir, err, "history.csv")

    def fields(self, x: PETSc.Vec, time: float, load_factor: float, velocity: Optional[PETSc.Vec] = None) -> None:
        """Queue field step k: positions, displacements (and velocities ṙ where the run writes
        them: from `velocity`, the coordinates' rates, else zero), plastic strains."""
        shells = self.asm.model.num_nodes > 0
        if not shells and not self.boxes:        # nothing to draw: history.csv holds the motion
            return
        self.event.begin()
        xa = x.getArray(readonly=True)
        k = len(self.steps_written)
        vecs = []
        if shells:
            pos = self._gather_positions(x)
            self.position.setArray(pos.ravel())
            self.displacement.setArray((pos - self._pos_ref).ravel())
            vecs += [self.position, self.displacement]
            if self.velocity is not None:
                rates = (self._gather_positions(velocity) if velocity is not None
                         else np.zeros(self.velocity.getLocalSize()))
                self.velocity.setArray(rates.ravel())  # type: ignore[arg-type]  # (an array)
                vecs.append(self.velocity)
        if self.boxes:
            if self.box_position.getLocalSize():
                corners = self._box_corners(xa)
                self.box_position.setArray(corners.ravel())
                self.box_displacement.setArray((corners - self._box_ref).ravel())
            vecs += [self.box_position, self.box_displacement]
        if self.layers:
            self._fill_cell_fields()
            vecs += [self.eps_p_layers, self.eps_p_max]
        snapshot = []
        for v in vecs:
            c = v.copy()
            c.setName(v.getName())
            snapshot.append(c)
        self._local_sums.append(field_checksum_share(snapshot))
        self._pending.append((k, snapshot))
        self._queued += 1
        self.steps_written.append((k, time, load_factor))
        if self._flush_due():
            self._publish()
        self.event.end()

    def _flush_due(self):
        """Whether to publish now (collective): when the next field step, as far off as
        this one was from the one before, would come later than flush_interval after
        the last publication (so a queued step waits about flush_interval at most).
        Decided on rank 0: the ranks' clocks differ."""
        if self.flush_interval <= 0.0:
            return True
        now = time.perf_counter()
        due = (now - self._last_flush) + (now - self._last_field) >= self.flush_interval
        self._last_field = now
        if self.comm.getSize() > 1:
            due = self.comm.tompi4py().bcast(due, root=0)
        return due

    def flush(self) -> None:
        """Publish every queued field step in fields.h5 and fields.xdmf (collective; a
        checkpoint and the run's end call it)."""
        if self._queued:
            self.event.begin()
            self._publish()
            self.event.end()

    # fields.h5 is never open for writing: the queued steps are appended to a shadow copy
    # that lags one publication behind, which then replaces fields.h5 by a rename, and the
    # old fields.h5 (kept by a hard link) becomes the next shadow.  A kill at any moment
    # (SIGKILL included) therefore leaves fields.h5 complete, with every step up to the
    # last publication; each step is written twice (once into each file).
    SHADOW, PREVIOUS = ".fields.shadow.h5", ".fields.previous.h5"

    def _publish(self):
        shadow = self.dir / self.SHADOW
        mode = PETSc.Viewer.FileMode.APPEND if self._shadow_exists else PETSc.Viewer.FileMode.WRITE
        failure = None
        with self.capture():
            try:
                self._write_shadow(shadow, mode)
            except (PETSc.Error, OSError) as err:
                failure = describe(self.dir, err, "fields.h5")
                if self.rank == 0:       # the torn shadow: its space back (a restart copies fields.h5 anew)
                    shadow.unlink(missing_ok=True)
            # (the failed viewer is freed with the exception, here: PETSc's complaint about
            # closing it goes to the capture too)
        raise_if_any(self.comm, failure)      # fields.h5 is as the last publication left it
        if self.rank == 0:
            try:
                published, previous = self.dir / "fields.h5", self.dir / self.PREVIOUS
                previous.unlink(missing_ok=True)
                if published.exists():
                    try:
                        os.link(published, previous)
                    except OSError:              # a file system without hard links: a copy
                        shutil.copyfile(published, previous)
                os.replace(shadow, published)
                if previous.exists():
                    os.replace(previous, shadow)
            except OSError as err:
                failure = describe(self.dir, err, "fields.h5")
        raise_if_any(self.comm, failure)
        # the new shadow is the old fields.h5, if there was one: it lacks the steps just
        # published only; with none, the next shadow is written afresh with every step
        self._shadow_exists, self._fields_exist = self._fields_exist, True
        if self._shadow_exists:
            for _, saved in self._pending[:len(self._pending) - self._queued]:
                for v in saved:
                    v.destroy()
            self._pending = self._pending[len(self._pending) - self._queued:]
        self._queued = 0
        self._published = len(self.steps_written)
        self._last_flush = time.perf_counter()
        # the published steps' checksums: one reduction for the publication
        shares = np.array(self._local_sums, dtype=np.uint64)
        if self.comm.getSize() > 1:
            from mpi4py import MPI
            total = np.zeros_like(shares)
            self.comm.tompi4py().Allreduce(shares, total, op=MPI.SUM)    # modulo 2^64, as the shares
            shares = total
        self._checksums += [f"{int(c):016x}" for c in shares]
        self._local_sums = []
        if self.rank == 0:
            try:
                self._write_xdmf()
            except OSError as err:
                failure = describe(self.dir, err, "fields.xdmf")
                (self.dir / "fields.xdmf.tmp").unlink(missing_ok=True)
        raise_if_any(self.comm, failure)

    def _write_shadow(self, shadow, mode):
        viewer = PETSc.ViewerHDF5().create(str(shadow), mode=mode, comm=self.comm)
        viewer.pushTimestepping()
        for step, saved in self._pending:
            viewer.setTimestep(step)
            for v in saved:
                viewer.view(v)
        viewer.popTimestepping()
        viewer.destroy()

    def _recover_shadow(self):
        """On --restart: fields.h5 is complete (see _publish); make the shadow its copy."""
        published = self.dir / "fields.h5"
        (self.dir / self.PREVIOUS).unlink(missing_ok=True)
        if published.exists():
            shutil.copyfile(published, self.dir / self.SHADOW)
            return True
        (self.dir / self.SHADOW).unlink(missing_ok=True)
        return False

    def _write_xdmf(self):
        """One grid per field step: the shells (quadrilaterals) and the rigid bodies' boxes
        (hexahedra), together a spatial collection when both are present."""
        model = self.asm.model
        published = self.steps_written[:self._published]
        nsteps = len(published)
        items = []
        if model.num_nodes:
            conn = np.concatenate([m.elements for m in model.meshes.values()])
            items.append(f'<DataItem Name="connectivity" Dimensions="{len(conn)} 4" NumberType="Int" Format="XML">'
                         + "\n".join(" ".join(map(str, row)) for row in conn) + "</DataItem>")
        if self.boxes:
            nb = len(self.boxes)
            items.append(f'<DataItem Name="rigid_connectivity" Dimensions="{nb} 8" NumberType="Int" Format="XML">'
                         + " ".join(map(str, range(8 * nb))) + "</DataItem>")
        grids = []
        for k, t, lam in published:
            parts = []
            if model.num_nodes:
                parts.append(self._shell_grid(k, nsteps, len(conn)))
            if self.boxes:
                parts.append(self._box_grid(k, nsteps))
            # the step's checksum (field_checksum_share) as an attribute of its Time: XDMF
            # readers (ParaView, meshio) read the Value alone
            time_tag = f'<Time Value="{t!r}" Checksum="{self._checksums[k]}"/>'
            lam_tag = (f'<Attribute Name="load_factor" AttributeType="Scalar" Center="Grid">'
                       f'<DataItem Dimensions="1" Format="XML">{lam!r}</DataItem></Attribute>')
            if len(parts) == 1:
                name, body = parts[0]
                grids.append(f'<Grid Name="step{k}" GridType="Uniform">{time_tag}{body}{lam_tag}</Grid>')
            else:
                grids.append(f'<Grid Name="step{k}" GridType="Collection" CollectionType="Spatial">{time_tag}'
                             + "".join(f'<Grid Name="{name}" GridType="Uniform">{body}{lam_tag}</Grid>'
                                       for name, body in parts) + "</Grid>")
        text = ('<?xml version="1.0" ?>\n<Xdmf Version="3.0"><Domain>' + "".join(items)
                + '<Grid Name="history" GridType="Collection" CollectionType="Temporal">'
                + "".join(grids) + "</Grid></Domain></Xdmf>\n")
        tmp = self.dir / "fields.xdmf.tmp"
        tmp.write_text(text)
        os.replace(tmp, self.dir / "fields.xdmf")

    @staticmethod
    def _slab(name, k, nsteps, n):
        """Step k of an (nsteps, n, 3) dataset of fields.h5."""
        return (f'<DataItem ItemType="HyperSlab" Dimensions="{n} 3" Type="HyperSlab">'
                f'<DataItem Dimensions="3 3" Format="XML">{k} 0 0 1 1 1 1 {n} 3</DataItem>'
                f'<DataItem Dimensions="{nsteps} {n} 3" Format="HDF" NumberType="Float" Precision="8">'
                f'fields.h5:/{name}</DataItem></DataItem>')

    def _shell_grid(self, k, nsteps, ne):
        nn = self.asm.model.num_nodes
        cells = ""
        velocity = "" if self.velocity is None else (
            f'<Attribute Name="velocity" AttributeType="Vector" Center="Node">'
            f'{self._slab("velocity", k, nsteps, nn)}</Attribute>')
        if self.layers:
            def cslab(name, first, count, dims):
                return (f'<DataItem ItemType="HyperSlab" Dimensions="{ne}" Type="HyperSlab">'
                        f'<DataItem Dimensions="3 {len(dims)}" Format="XML">{first} '
                        f'{" ".join(["1"] * len(dims))} {count}</DataItem>'
                        f'<DataItem Dimensions="{" ".join(map(str, dims))}" Format="HDF" NumberType="Float" '
                        f'Precision="8">fields.h5:/{name}</DataItem></DataItem>')
            cells += (f'<Attribute Name="eps_p_max" AttributeType="Scalar" Center="Cell">'
                      f'{cslab("eps_p_max", f"{k} 0", f"1 {ne}", (nsteps, ne))}</Attribute>')
            for layer in range(self.layers):
                cells += (f'<Attribute Name="eps_p_layer{layer}" AttributeType="Scalar" Center="Cell">'
                          f'{cslab("eps_p_layers", f"{k} 0 {layer}", f"1 {ne} 1", (nsteps, ne, self.layers))}'
                          '</Attribute>')
        return "shells", (
            f'<Topology TopologyType="Quadrilateral" NumberOfElements="{ne}">'
            f'<DataItem Reference="XML">/Xdmf/Domain/DataItem[@Name="connectivity"]</DataItem></Topology>'
            f'<Geometry GeometryType="XYZ">{self._slab("position", k, nsteps, nn)}</Geometry>'
            f'<Attribute Name="displacement" AttributeType="Vector" Center="Node">'
            f'{self._slab("displacement", k, nsteps, nn)}</Attribute>{velocity}{cells}')

    def _box_grid(self, k, nsteps):
        nb = len(self.boxes)
        return "rigid_bodies", (
            f'<Topology TopologyType="Hexahedron" NumberOfElements="{nb}">'
            f'<DataItem Reference="XML">/Xdmf/Domain/DataItem[@Name="rigid_connectivity"]</DataItem></Topology>'
            f'<Geometry GeometryType="XYZ">{self._slab("rigid_position", k, nsteps, 8 * nb)}</Geometry>'
            f'<Attribute Name="displacement" AttributeType="Vector" Center="Node">'
            f'{self._slab("rigid_displacement", k, nsteps, 8 * nb)}</Attribute>')

    def run_json(self, info: dict[str, Any]) -> None:
        if self.rank == 0:
            write_run_json(self.dir, info)

    def close(self) -> None:
        """Close history.csv (the queued field steps are published by flush(), which the run
        record calls where every rank gets to it)."""
        if self.rank == 0 and not self._csv_file.closed:
            try:
                self._csv_file.close()
            except OSError as err:            # its last buffered row: a disk that filled
                self.write_failure = self.write_failure or describe(self.dir, err, "history.csv")

    def finish_record(self, failed: bool) -> None:
        """After run.json: the reserve goes; the C libraries' dumps of a failed write become
        error.log (rank r > 0: error.rank<r>.log), an empty capture is removed."""
        dump = self.capture.text()
        self.capture.close(keep=False)
        if failed and dump:
            log = self.dir / ("error.log" if self.rank == 0 else f"error.rank{self.rank}.log")
            try:
                with open(log, "a") as f:
                    f.write("the libraries' messages while writing:\n" + dump)
            except OSError:
                pass
            self.capture.path.unlink(missing_ok=True)
        if self.rank == 0:
            self.reserve.release()


# the tables an analysis writes beside history.csv (analyses.py: modal, buckling)
ANALYSIS_TABLES = ("modes.csv", "buckling.csv", "modes.h5")


def write_modes(path: Union[str, Path], vectors: Sequence[np.ndarray], values: Sequence[float], kind: str,
                ndofs: int, comm: Any) -> None:
    """modes.h5: dataset "modes" (modes x coordinates, the model's global order; each mode
    scaled to a largest position component of 1), "values" (ω² or λ), attributes kind and
    coordinates; gathered on rank 0 (the ranks own contiguous ranges), through a renamed
    copy.  What [[imperfection]] reads (model.py)."""
    import h5py
    mpi = comm.tompi4py()
    parts = mpi.gather([np.asarray(v) for v in vectors], root=0)
    if comm.getRank() == 0:
        modes = np.array([np.concatenate([p[k] for p in parts]) for k in range(len(vectors))]).reshape(-1, ndofs)
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        with h5py.File(tmp, "w") as f:
            f.create_dataset("modes", data=modes)
            f.create_dataset("values", data=np.asarray(values, float))
            f.attrs["kind"] = kind
            f.attrs["coordinates"] = ndofs
        os.replace(tmp, path)
    comm.barrier()


def write_table(path: Union[str, Path], columns: Sequence[str], rows: Sequence[Sequence[float]], comm: Any) -> None:
    """A CSV table (rank 0), through a renamed copy: a kill meanwhile leaves no torn file."""
    if comm.getRank() == 0:
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(columns)
            w.writerows([[_fmt(v) for v in row] for row in rows])
        os.replace(tmp, path)
    comm.barrier()


def remove_checkpoints(out_dir: Union[str, Path]) -> None:
    """Empty OUT/restart of the files our checkpoints consist of (restart.py's names only:
    a user's own files there are left, and so is the folder then)."""
    d = Path(out_dir) / "restart"
    if not d.is_dir() or d.is_symlink():
        return
    for f in d.iterdir():
        if (f.name in ("state.json", "state.json.tmp", "scene.json", "scene.json.tmp")
                or (f.name.startswith("checkpoint_") and f.name.endswith((".h5", ".h5.tmp")))
                or (f.name.startswith("rank") and f.name.endswith(".npz"))) and not f.is_dir():
            f.unlink(missing_ok=True)
    try:
        d.rmdir()
    except OSError:
        pass


def history_rows(path: Union[str, Path], columns: Sequence[str], last_step: int) -> list[list[str]]:
    """The rows of a history.csv up to step last_step, checked: the header must be
    `columns`, every row up to last_step whole (as many numbers as columns, steps
    counting up).  Rows after last_step (written after the checkpoint, possibly torn by a
    kill: a partial line, a zero-filled tail) are dropped.  ValueError names the line."""
    with open(path, newline="", errors="strict") as f:
        rows = list(csv.reader(line for line in f if "\0" not in line))
    if not rows or rows[0] != columns:
        raise ValueError(f"{path}: its columns are not this scene's probes (header {rows[0] if rows else 'missing'})")
    out, previous = [rows[0]], -1
    for line, r in enumerate(rows[1:], start=2):
        if not r:
            raise ValueError(f"{path}: line {line} is blank")
        try:
            step = int(r[0])
            [float(v) for v in r[1:]]
        except ValueError:
            raise ValueError(f"{path}: line {line} is not a row of numbers") from None
        if step > last_step:
            break
        if len(r) != len(columns) or step <= previous:
            raise ValueError(f"{path}: line {line} is not a whole row after step {previous}")
        out.append(r)
        previous = step
    if previous != last_step and last_step > 0:
        raise ValueError(f"{path}: holds steps up to {previous}, the checkpoint is of step {last_step}")
    return out


# Field steps carry a 64-bit checksum, recorded in fields.xdmf: each value's IEEE bits mixed
# with its place (the dataset's number among the step's datasets in name order, its index in
# the dataset's global order) by splitmix64's finaliser, summed modulo 2^64.  A sum is
# rank-count independent (each rank adds its own part in memory, one reduction per
# publication; no file is read back), and any changed value, swapped pair or shifted block
# changes it but with probability 2^-64.
_GOLDEN, _MIX1, _MIX2 = np.uint64(0x9E3779B97F4A7C15), np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)


def _mixed_sum(values, first_index, dataset_number):
    """Σ splitmix64(bits(v_i) ^ (place_i · φ)) mod 2^64 over a block of one dataset."""
    bits = np.ascontiguousarray(values, dtype="<f8").ravel().view(np.uint64)
    with np.errstate(over="ignore"):
        place = np.arange(first_index, first_index + bits.size, dtype=np.uint64) + np.uint64(dataset_number << 40)
        z = bits ^ (place * _GOLDEN)
        z = (z ^ (z >> np.uint64(30))) * _MIX1
        z = (z ^ (z >> np.uint64(27))) * _MIX2
        z = z ^ (z >> np.uint64(31))
        return int(z.sum(dtype=np.uint64))


def field_checksum_share(vecs: Sequence[PETSc.Vec]) -> int:
    """This rank's share of one field step's checksum: its own part of each dataset (Vecs
    named as the datasets, in their global order)."""
    names = sorted(v.getName() for v in vecs)
    total = 0
    for v in vecs:
        lo, _ = v.getOwnershipRange()
        total += _mixed_sum(v.getArray(readonly=True), lo, names.index(v.getName()))
    return total % 2**64


def field_step_checksums(h5: Any, steps: Sequence[int]) -> list[str]:
    """The checksum (16 hex digits) of each of the field steps `steps` of an open fields.h5
    (h5py), as field_checksum_share summed over the ranks made it."""
    names = sorted(h5)
    return [f"{sum(_mixed_sum(h5[name][k], 0, i) for i, name in enumerate(names)) % 2**64:016x}" for k in steps]


def check_resumable(out_dir: Union[str, Path], meta: dict[str, Any], probe_names: Sequence[str],
                    comm: Any) -> None:
    """Before a restart writes anything: history.csv holds whole rows up to the checkpoint's
    step, and fields.h5 every field step the checkpoint lists, readable and, where
    fields.xdmf records their digests, unchanged.  RestartError (collective)."""
    from .restart import RestartError
    problem = None
    if comm.getRank() == 0:
        d = Path(out_dir)
        try:
            history_rows(d / "history.csv", ["step", "time", "load_factor", "iterations", *probe_names],
                         meta["step"])
            n = len(meta["steps_written"])
            if n:
                problem = _check_fields(d, n)
        except FileNotFoundError as err:
            problem = f"{err.filename} is missing"
        except (OSError, ValueError, UnicodeDecodeError) as err:
            problem = str(err)
    problem = comm.tompi4py().bcast(problem, root=0)
    if problem:
        raise RestartError(f"--restart {out_dir}: {problem}: the results cannot be continued (rerun from the start, "
                           "or restore the file)")


def _check_fields(d, n):
    """None when fields.h5 holds its first n field steps intact, else what is wrong."""
    problems, _ = field_problems(d, n, "the checkpoint")
    return problems[0] if problems else None


def field_problems(d: Path, n: int, lister: str) -> tuple[list[str], int]:
    """What is wrong with fields.h5 of folder d for its first n field steps (listed by
    `lister`, for the messages): missing, unreadable, holding fewer steps, each step whose
    checksum is not the one fields.xdmf records.  Returns (problems, the steps checked
    against a recorded checksum); --restart takes the first problem, verify all."""
    import h5py
    path = d / "fields.h5"
    if not path.is_file():
        return [f"{path} is missing ({n} field steps listed in {lister})"], 0
    recorded = recorded_checksums(d / "fields.xdmf")
    try:
        with h5py.File(path, "r") as f:
            if not len(f):
                return [f"{path} holds no fields"], 0
            for name in f:
                if f[name].shape[0] < n:
                    return [f"{path}: {name} holds {f[name].shape[0]} field steps, {lister} lists {n}"], 0
            steps = [k for k in range(n) if k in recorded]
            bad = [k for k, checksum in zip(steps, field_step_checksums(f, steps)) if checksum != recorded[k]]
    except Exception as err:        # noqa: BLE001 (h5py on a damaged file: OSError, KeyError, ValueError ...)
        return [f"{path} cannot be read ({type(err).__name__}: {err})"], 0
    return [f"{path}: field step {k} is damaged (its checksum is not the one recorded in fields.xdmf)"
            for k in bad], len(steps)


def recorded_checksums(xdmf: Union[str, Path]) -> dict[int, str]:
    """{field step: checksum} as fields.xdmf records them ({} for a file without them)."""
    import xml.etree.ElementTree as ET
    try:
        root = ET.parse(xdmf).getroot()
    except (OSError, ET.ParseError):
        return {}
    out: dict[int, str] = {}
    for grid in root.iter("Grid"):
        tag, name = grid.find("Time"), grid.get("Name", "")
        if tag is not None and tag.get("Checksum") and name.startswith("step") and name[4:].isdigit():
            out[int(name[4:])] = str(tag.get("Checksum"))
    return out


def write_run_json(out_dir: Union[str, Path], info: dict[str, Any], tmp_name: str = "run.json.tmp") -> None:
    """run.json, replaced atomically (a reader never sees half of it)."""
    tmp = Path(out_dir) / tmp_name
    text = json.dumps(info, indent=2, default=_json_default) + "\n"
    try:
        tmp.write_text(text)
        os.replace(tmp, Path(out_dir) / "run.json")
    except OSError:
        # a full disk: the space kept back for the run's record (io/write_guard.py), then again
        tmp.unlink(missing_ok=True)
        Reserve(out_dir).release()
        try:
            tmp.write_text(text)
            os.replace(tmp, Path(out_dir) / "run.json")
        except OSError:
            tmp.unlink(missing_ok=True)
            raise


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
