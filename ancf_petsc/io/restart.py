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

Trust (docs/guide/promises.md): restart/ is read, never followed.  Every file name in
state.json must be a bare `checkpoint_<step>.h5` inside restart/ (anything else refuses
the restart, and nothing is deleted by its name); each entry carries the SHA-256 of its
file, verified before the file is opened (a damaged one is skipped like a torn one); and
the scene must be the one checkpointed: `restart/scene.json` holds the validated scene
(less the keys a restart may change, RESTART_MAY_CHANGE), and any other key that differs
is named in the refusal.
"""
import contextlib
import hashlib
import json
import math
import os
import re
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any, Callable, Optional, Union

import numpy as np
from petsc4py import PETSc

from .write_guard import describe, raise_if_any

__all__ = ["CHECKPOINT_NAME", "Checkpoint", "ENTRY_KEYS", "FORMAT", "KEEP", "RESTART_MAY_CHANGE",
           "RestartError", "SCENE_FILE", "check_scene", "checked_state", "file_digest", "fingerprint_digest",
           "load", "load_for", "save", "scene_fingerprint", "write_temporary", "write_vectors"]

FORMAT = 2          # 1: per-rank npz files (same rank count only), before 2026-12-15
KEEP = 2            # complete checkpoints kept (the newest and its predecessor)


class RestartError(RuntimeError):
    pass


CHECKPOINT_NAME = re.compile(r"checkpoint_[0-9]{1,12}\.h5")     # fullmatch only
SCENE_FILE = "scene.json"

# scene keys (dotted prefixes) a restart may change: where the run ends, what and how often
# it writes, and how hard Newton tries (a restart after a failed step may need more);
# everything else defines the model or its time discretisation (dt, rho_inf, integrator)
# and must be the checkpoint's
RESTART_MAY_CHANGE = ("title", "analysis.t_end", "analysis.tolerance", "analysis.max_iterations",
                      "analysis.max_cutbacks", "analysis.newton", "analysis.max_contraction",
                      "analysis.predictor", "output.", "petsc.")


def _may_change(key, keys=RESTART_MAY_CHANGE):
    return any(key == k or (k.endswith(".") and key.startswith(k)) for k in keys)


def file_digest(path: Union[str, Path], chunk: int = 1 << 20) -> str:
    """SHA-256 of a file's bytes (hex)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def _flatten(value, key, out):
    if is_dataclass(value):
        value = asdict(value)
    if isinstance(value, dict):
        for k in sorted(value):
            _flatten(value[k], f"{key}.{k}" if key else str(k), out)
    elif isinstance(value, list) and value and all(isinstance(v, dict) and "name" in v for v in value):
        for v in value:                       # bodies, probes: by name (as --set addresses them)
            _flatten(v, f"{key}.{v['name']}", out)
    elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
        for i, v in enumerate(value):
            _flatten(v, f"{key}.{i}", out)
    else:
        out[key] = value


def scene_fingerprint(scene: dict[str, Any], may_change: tuple[str, ...] = RESTART_MAY_CHANGE) -> dict[str, Any]:
    """The validated scene as {dotted key: value}, less the keys a restart may change
    (dotted keys or prefixes ending in "."); a grid surface's points file is represented by
    its content's digest (the file may move, its points may not change)."""
    flat: dict[str, Any] = {}
    _flatten(scene, "", flat)
    for k, v in list(flat.items()):
        if k.startswith("body.") and k.endswith(".points") and isinstance(v, str):
            try:
                flat[k] = "sha256:" + file_digest(v)
            except OSError:
                flat[k] = "unreadable:" + v
    return {k: v for k, v in flat.items() if not _may_change(k, may_change)}


def fingerprint_digest(fingerprint: Optional[dict[str, Any]]) -> str:
    return hashlib.sha256(json.dumps(fingerprint, sort_keys=True, default=str).encode()).hexdigest()


def _canonical(v):
    return json.loads(json.dumps(v, default=str))


def _dir(out_dir):
    return Path(out_dir) / "restart"


def _vec(comm, local, name):
    v = PETSc.Vec().createMPI((local.size, PETSc.DECIDE), comm=comm)
    v.setArray(local)
    v.setName(name)
    return v


def save(out_dir: Union[str, Path], comm: Any, meta: dict[str, Any], chunks: dict[str, Any],
         fingerprint: Optional[dict[str, Any]] = None, capture: Callable[..., Any] = contextlib.nullcontext) -> None:
    """Write one checkpoint.  chunks: {name: this rank's part of the global array, in
    rank order} (a replicated array: the whole array on rank 0, an empty one elsewhere);
    fingerprint: scene_fingerprint of the run's scene (written once, to restart/scene.json,
    and its digest into every entry); capture: where the C libraries' messages of a failed
    write go (io/write_guard.CapturedStderr).  A failed write raises OutputError on every
    rank and leaves the checkpoints before it as they were."""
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
    write_temporary(tmp, comm, chunks, step, out_dir, f"the checkpoint {name}", capture)
    failure = None
    if rank == 0:
        try:
            _publish_checkpoint(d, tmp, name, meta, comm, fingerprint)
        except OSError as err:
            failure = describe(out_dir, err, f"the checkpoint {name}")
            for t in (tmp, d / "state.json.tmp", d / (SCENE_FILE + ".tmp")):
                t.unlink(missing_ok=True)
    raise_if_any(comm, failure)


def write_temporary(tmp: Path, comm: Any, chunks: dict[str, Any], step: int, out_dir: Union[str, Path], what: str,
                    capture: Callable[..., Any]) -> None:
    """write_vectors into the temporary tmp, the C libraries' messages to capture; a failed
    write removes the torn temporary and raises OutputError (naming `what`) on every rank."""
    failure = None
    with capture():
        try:
            write_vectors(tmp, comm, chunks, step)
        except (PETSc.Error, OSError) as err:
            failure = describe(out_dir, err, what)
        # (the failed viewer is freed with the exception, here: PETSc's words go to the capture)
    raise_if_any(comm, failure, lambda: tmp.unlink(missing_ok=True) if comm.getRank() == 0 else None)


def write_vectors(tmp: Union[str, Path], comm: Any, chunks: dict[str, Any], step: int) -> None:
    """chunks as global vectors into a new HDF5 file (PETSc's parallel viewer), then the
    dataset `complete` holding step: a file that has it is whole."""
    viewer = PETSc.ViewerHDF5().create(str(tmp), mode="w", comm=comm)
    vecs = []
    for key, local in chunks.items():
        v = _vec(comm, np.ascontiguousarray(local, dtype=float).ravel(), key)
        viewer.view(v)
        vecs.append(v)
    # written last: a file that has it is complete
    marker = _vec(comm, np.array([float(step)]) if comm.getRank() == 0 else np.zeros(0), "complete")
    viewer.view(marker)
    viewer.destroy()
    for v in vecs + [marker]:
        v.destroy()


def _publish_checkpoint(d, tmp, name, meta, comm, fingerprint):
    """Rank 0: the written checkpoint renamed into place, then state.json replaced."""
    os.replace(tmp, d / name)
    entry = {**meta, "file": name, "sha256": file_digest(d / name)}
    if fingerprint is not None:
        entry["scene_sha256"] = fingerprint_digest(fingerprint)
        if not (d / SCENE_FILE).exists():
            t = d / (SCENE_FILE + ".tmp")
            t.write_text(json.dumps(fingerprint, sort_keys=True, default=str))
            os.replace(t, d / SCENE_FILE)
    entries = [entry] + [e for e in _entries(d) if e.get("file") != name]
    keep, drop = entries[:KEEP], entries[KEEP:]
    t = d / "state.json.tmp"
    # compact: json's C encoder (indent would use the pure-Python one, ms per step)
    t.write_text(json.dumps({"format": FORMAT, "ranks": comm.getSize(), "checkpoints": keep}))
    os.replace(t, d / "state.json")
    for e in drop:
        # only a name this module writes, inside restart/ (never a path read from a file)
        if isinstance(e.get("file"), str) and CHECKPOINT_NAME.fullmatch(e["file"]):
            (d / e["file"]).unlink(missing_ok=True)


def _entries(d):
    """The checkpoints state.json lists, those of a valid shape only (a damaged state.json
    lists none: the run writes its own)."""
    try:
        state = json.loads((d / "state.json").read_text())
        return checked_state(state, d)["checkpoints"]
    except (OSError, ValueError, RestartError):
        return []


# what every checkpoint entry holds, and the type of each value
ENTRY_KEYS = {"file": str, "step": int, "time": float, "next_dt": float, "iterations": int,
              "steps_written": list, "integrator": str, "coordinates": int, "t_end": float}


def checked_state(state: Any, d: Path) -> dict[str, Any]:
    """state.json as written by save(), or RestartError naming what is wrong with it: the
    file names must be bare checkpoint names inside restart/ (never a path)."""
    where = d / "state.json"
    if not isinstance(state, dict) or not isinstance(state.get("checkpoints"), list):
        raise RestartError(f"{where}: not a checkpoint list (a table with 'format' and 'checkpoints')")
    if state.get("format") != FORMAT:
        raise RestartError(f"{where}: the checkpoint was written by an older version (per-rank files); "
                           "rerun from the start")
    for i, e in enumerate(state["checkpoints"]):
        if not isinstance(e, dict):
            raise RestartError(f"{where}: checkpoints[{i}] is not a table")
        for key, kind in ENTRY_KEYS.items():
            v = e.get(key)
            ok = (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)) if kind is float \
                else isinstance(v, kind) and not isinstance(v, bool)
            if not ok:
                raise RestartError(f"{where}: checkpoints[{i}].{key} is missing or not a {kind.__name__} "
                                   f"(got {v!r})")
        if not CHECKPOINT_NAME.fullmatch(e["file"]):
            raise RestartError(f"{where}: checkpoints[{i}].file = {e['file']!r} is not a checkpoint of this "
                               "folder (a bare name checkpoint_<step>.h5 inside restart/): refused, nothing "
                               "deleted")
        if e["step"] < 0 or e["coordinates"] < 0 or e["next_dt"] <= 0 or e["time"] < 0:
            raise RestartError(f"{where}: checkpoints[{i}] holds impossible values (step, time, next_dt)")
        sw = e["steps_written"]
        if not all(isinstance(r, list) and len(r) == 3 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                              for x in r) for r in sw):
            raise RestartError(f"{where}: checkpoints[{i}].steps_written is not a list of [index, time, "
                               "load factor]")
        if "sha256" in e and not (isinstance(e["sha256"], str) and re.fullmatch(r"[0-9a-f]{64}", e["sha256"])):
            raise RestartError(f"{where}: checkpoints[{i}].sha256 is not a SHA-256 digest")
    return state


class Checkpoint:
    """One readable checkpoint: its meta (state.json entry) and `read(name, local_size)`,
    the part of a stored global array that this rank's partition owns (local_size = None:
    a replicated array, the whole of it on every rank)."""

    def __init__(self, path: Union[str, Path], meta: dict[str, Any], comm: Any) -> None:
        self.path, self.meta, self.comm = path, meta, comm
        self._viewer = PETSc.ViewerHDF5().create(str(path), mode="r", comm=comm)

    def read_or(self, name: str, local_size: Optional[int], default: Any) -> Any:
        """read(name, local_size), or default where the checkpoint has no such dataset (one
        written by a version that did not store it)."""
        try:
            return self.read(name, local_size)
        except RestartError:
            return default

    def read(self, name: str, local_size: Optional[int]) -> np.ndarray:
        comm = self.comm
        replicated = local_size is None
        v = PETSc.Vec().create(comm=comm)
        v.setName(name)
        if local_size is not None:                 # (not replicated)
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

    def close(self) -> None:
        self._viewer.destroy()


def _gather_to_zero(v):
    """The whole of a parallel Vec as an array on rank 0 (None elsewhere)."""
    scatter, seq = PETSc.Scatter.toZero(v)
    scatter.scatter(v, seq, PETSc.InsertMode.INSERT_VALUES, PETSc.ScatterMode.FORWARD)
    out = seq.getArray(readonly=True).copy() if v.getComm().getRank() == 0 else None
    scatter.destroy()
    seq.destroy()
    return out


def load(out_dir: Union[str, Path], comm: Any, log: Callable[..., None] = print) -> "Checkpoint":
    """The newest complete checkpoint of out_dir that can be read (a torn or unreadable
    newer one is reported through `log` and skipped)."""
    d = _dir(out_dir)
    if not (d / "state.json").exists():
        raise RestartError(f"--restart {out_dir}: no checkpoint ({d / 'state.json'} does not exist)")
    try:
        state = json.loads((d / "state.json").read_text())
    except (OSError, ValueError) as err:
        raise RestartError(f"--restart {out_dir}: unreadable {d / 'state.json'} ({err})") from None
    try:
        state = checked_state(state, d)
    except RestartError as err:
        raise RestartError(f"--restart {out_dir}: {err}") from None
    problems = []
    for meta in state["checkpoints"]:
        path = d / meta["file"]
        try:
            if path.is_symlink() or not path.is_file():
                raise RestartError(f"{path} is missing" if not path.exists() else f"{path} is not a plain file")
            # rank 0 hashes, every rank learns the verdict (collective)
            bad = None
            if comm.getRank() == 0 and "sha256" in meta:
                digest = file_digest(path)
                if digest != meta["sha256"]:
                    bad = f"{path} is damaged (its SHA-256 is not the one recorded when it was written)"
            bad = comm.tompi4py().bcast(bad, root=0)
            if bad:
                raise RestartError(bad)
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


def check_scene(restart: Union[str, Path], fingerprint: Optional[dict[str, Any]], meta: dict[str, Any]) -> None:
    """RestartError naming the keys in which the scene differs from the checkpointed one."""
    recorded = meta.get("scene_sha256")
    if recorded is None or fingerprint_digest(fingerprint) == recorded:
        return                     # (a checkpoint of a version that recorded no scene: the counts decide)
    path = _dir(restart) / SCENE_FILE
    try:
        old = json.loads(path.read_text())
        if not isinstance(old, dict) or fingerprint_digest(old) != recorded:
            raise ValueError("not the scene the checkpoint recorded")
    except (OSError, ValueError) as err:
        raise RestartError(f"--restart {restart}: the scene is not the checkpointed one, and {path} cannot tell "
                           f"where ({err})") from None
    new = _canonical(fingerprint)
    changed = sorted(k for k in set(old) | set(new) if old.get(k, "(absent)") != new.get(k, "(absent)"))
    shown = ", ".join(f"{k} (checkpoint {old.get(k, '(absent)')!r}, now {new.get(k, '(absent)')!r})"
                      for k in changed[:5]) + (f" and {len(changed) - 5} more" if len(changed) > 5 else "")
    raise RestartError(f"--restart {restart}: the scene differs from the checkpointed one in {shown}; a restart "
                       f"may change only {', '.join(k.rstrip('.') + ('.*' if k.endswith('.') else '') for k in RESTART_MAY_CHANGE)}")


def load_for(restart: Optional[Union[str, Path]], analysis: Any, model: Any, comm: Any,
             log: Callable[..., None] = print, fingerprint: Optional[dict[str, Any]] = None) -> Optional["Checkpoint"]:
    """The checkpoint to continue from (--restart), checked against the scene (its
    scene_fingerprint) before anything is written."""
    if restart is None:
        return None
    if analysis.type != "dynamic":
        raise RestartError("--restart continues dynamic runs")
    cp = load(restart, comm, log=log)
    try:
        if cp.meta["coordinates"] != model.ndofs:
            raise RestartError(f"--restart {restart}: the checkpoint has {cp.meta['coordinates']} coordinates, this "
                               f"scene {model.ndofs}: not the same model")
        if cp.meta["integrator"] != analysis.integrator:
            raise RestartError(f"--restart {restart}: the checkpoint is of integrator {cp.meta['integrator']!r}, "
                               f"the scene asks for {analysis.integrator!r}")
        if fingerprint is not None:
            check_scene(restart, fingerprint, cp.meta)
        t = cp.meta["time"]
        if analysis.t_end - t <= 1e-9 * analysis.dt:
            raise RestartError(f"--restart {restart}: the checkpoint is at t = {t!r} and analysis.t_end = "
                               f"{analysis.t_end!r}: nothing to continue (set a later t_end, e.g. --set "
                               f"analysis.t_end={2 * t if t > 0 else analysis.t_end!r})")
    except RestartError:
        cp.close()
        raise
    return cp
