"""Restart checkpoints of dynamic runs (`ancf-petsc run SCENE --restart DIR`).

Written beside field output steps (at most one per `output.checkpoint_interval` seconds,
always at the last step and where a signal stops the run: io/observers.Checkpoint) into
OUT/restart/, which a fresh run empties first:

- `checkpoint_<step>.h5`: the integrator state and the committed material history as
  *global* vectors through PETSc's parallel HDF5 viewer, each in the rank-independent
  global order (coordinates in the global numbering, element history in element order,
  replicated values such as the multipliers once).  A run checkpointed on 2 ranks
  therefore continues on 1 or 3: every rank reads back the part its own partition owns.
- `state.json`: the step, time, next time step, counters and field steps written of the
  two newest complete checkpoints, newest first.

Atomicity (a run may be killed with SIGKILL at any moment): a checkpoint is written as
`checkpoint_<step>.h5.tmp`, its last dataset `complete` holds the step; only after every
rank has closed the file is it renamed, and only then is state.json replaced (write to a
temporary, rename).  A kill at any point leaves state.json naming complete files.  On
load a checkpoint whose file cannot be read, lacks `complete` or whose sizes do not fit
the scene is skipped with a message, and the previous one is used.
"""
import json
import os
from pathlib import Path

import numpy as np
from petsc4py import PETSc

FORMAT = 2          # 1: per-rank npz files (same rank count only), before 2026-12-15
KEEP = 2            # complete checkpoints kept (the newest and its predecessor)


class RestartError(RuntimeError):
    pass


def _dir(out_dir):
    return Path(out_dir) / "restart"


def _vec(comm, local, name):
    v = PETSc.Vec().createMPI((local.size, PETSc.DECIDE), comm=comm)
    v.setArray(local)
    v.setName(name)
    return v


def save(out_dir, comm, meta, chunks):
    """Write one checkpoint.  chunks: {name: this rank's part of the global array, in
    rank order} (a replicated array: the whole array on rank 0, an empty one elsewhere)."""
    d = _dir(out_dir)
    rank = comm.getRank()
    if rank == 0:
        d.mkdir(parents=True, exist_ok=True)
        for old in d.glob("rank*_step*.npz"):       # format 1 leftovers
            old.unlink(missing_ok=True)
    comm.barrier()
    step = meta["step"]
    name = f"checkpoint_{step}.h5"
    tmp = d / (name + ".tmp")
    viewer = PETSc.ViewerHDF5().create(str(tmp), mode=PETSc.Viewer.FileMode.WRITE, comm=comm)
    vecs = []
    for key, local in chunks.items():
        v = _vec(comm, np.ascontiguousarray(local, dtype=float).ravel(), key)
        viewer.view(v)
        vecs.append(v)
    # written last: a file that has it is complete
    marker = _vec(comm, np.array([float(step)]) if rank == 0 else np.zeros(0), "complete")
    viewer.view(marker)
    viewer.destroy()
    for v in vecs + [marker]:
        v.destroy()
    comm.barrier()
    if rank == 0:
        os.replace(tmp, d / name)
        entries = [{**meta, "file": name}] + [e for e in _entries(d) if e.get("file") != name]
        keep, drop = entries[:KEEP], entries[KEEP:]
        t = d / "state.json.tmp"
        # compact: json's C encoder (indent would use the pure-Python one, ms per step)
        t.write_text(json.dumps({"format": FORMAT, "ranks": comm.getSize(), "checkpoints": keep}))
        os.replace(t, d / "state.json")
        for e in drop:
            (d / e["file"]).unlink(missing_ok=True)
    comm.barrier()


def _entries(d):
    try:
        state = json.loads((d / "state.json").read_text())
    except (OSError, ValueError):
        return []
    return state.get("checkpoints", []) if state.get("format") == FORMAT else []


class Checkpoint:
    """One readable checkpoint: its meta (state.json entry) and `read(name, local_size)`,
    the part of a stored global array that this rank's partition owns (local_size = None:
    a replicated array, the whole of it on every rank)."""

    def __init__(self, path, meta, comm):
        self.path, self.meta, self.comm = path, meta, comm
        self._viewer = PETSc.ViewerHDF5().create(str(path), mode=PETSc.Viewer.FileMode.READ, comm=comm)

    def read_or(self, name, local_size, default):
        """read(name, local_size), or default where the checkpoint has no such dataset (one
        written by a version that did not store it)."""
        try:
            return self.read(name, local_size)
        except RestartError:
            return default

    def read(self, name, local_size):
        comm = self.comm
        replicated = local_size is None
        v = PETSc.Vec().create(comm=comm)
        v.setName(name)
        if not replicated:
            v.setSizes((int(local_size), PETSc.DECIDE))
            v.setUp()
        try:
            v.load(self._viewer)
        except PETSc.Error:
            raise RestartError(f"{self.path}: dataset {name!r} is missing or does not fit this scene") from None
        if replicated:
            whole = comm.tompi4py().bcast(_gather_to_zero(v), root=0)
            v.destroy()
            return whole
        if v.getLocalSize() != local_size:
            raise RestartError(f"{self.path}: {name} holds {v.getSize()} values, this scene needs another count")
        out = v.getArray(readonly=True).copy()
        v.destroy()
        return out

    def close(self):
        self._viewer.destroy()


def _gather_to_zero(v):
    """The whole of a parallel Vec as an array on rank 0 (None elsewhere)."""
    scatter, seq = PETSc.Scatter.toZero(v)
    scatter.scatter(v, seq, PETSc.InsertMode.INSERT_VALUES, PETSc.ScatterMode.FORWARD)
    out = seq.getArray(readonly=True).copy() if v.getComm().getRank() == 0 else None
    scatter.destroy()
    seq.destroy()
    return out


def load(out_dir, comm, log=print):
    """The newest complete checkpoint of out_dir that can be read (a torn or unreadable
    newer one is reported through `log` and skipped)."""
    d = _dir(out_dir)
    if not (d / "state.json").exists():
        raise RestartError(f"--restart {out_dir}: no checkpoint ({d / 'state.json'} does not exist)")
    try:
        state = json.loads((d / "state.json").read_text())
    except (OSError, ValueError) as err:
        raise RestartError(f"--restart {out_dir}: unreadable {d / 'state.json'} ({err})") from None
    if state.get("format") != FORMAT:
        raise RestartError(f"--restart {out_dir}: the checkpoint was written by an older version (per-rank files); "
                           "rerun from the start")
    problems = []
    for meta in state["checkpoints"]:
        path = d / meta["file"]
        try:
            if not path.exists():
                raise RestartError(f"{path} is missing")
            cp = Checkpoint(path, meta, comm)
            complete = cp.read("complete", None)
            if complete.size != 1 or int(complete[0]) != meta["step"]:
                raise RestartError(f"{path} is incomplete")
            return cp
        except (RestartError, PETSc.Error) as err:
            problems.append(str(err))
            if comm.getRank() == 0:
                log(f"restart: skipping the checkpoint of step {meta['step']}: {err}")
    raise RestartError(f"--restart {out_dir}: no complete checkpoint ({'; '.join(problems) or 'none listed'})")


def load_for(restart, analysis, model, comm, log=print):
    """The checkpoint to continue from (--restart), checked against the scene."""
    if restart is None:
        return None
    if analysis.type != "dynamic":
        raise RestartError("--restart continues dynamic runs")
    cp = load(restart, comm, log=log)
    if cp.meta["coordinates"] != model.ndofs:
        raise RestartError(f"--restart {restart}: the checkpoint has {cp.meta['coordinates']} coordinates, this "
                           f"scene {model.ndofs}: not the same model")
    if cp.meta["integrator"] != analysis.integrator:
        raise RestartError(f"--restart {restart}: the checkpoint is of integrator {cp.meta['integrator']!r}, the "
                           f"scene asks for {analysis.integrator!r}")
    return cp
