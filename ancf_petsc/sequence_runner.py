"""Run a scene's sequence of analyses (io/sequence.py; docs/guide/sequences.md).

Each analysis runs as a scene of its own (single_run.set_up / single_run.solve) in a subfolder of
the results folder named after it, from the state the one before left (Carry).  After each
that finished, the state it leaves is stored as the sequence's boundary checkpoint
(io/boundary.py), which `--restart` continues from: the analyses up to the boundary keep
their results (their scene must be the one they ran), the next runs again from the stored
state (a dynamic one that left checkpoints of its own continues from the newest of them),
then the rest.  A sequence that finished continues only where analyses were appended.
"""
import json
import time
from pathlib import Path
from typing import Any, Callable, Optional, Union

import numpy as np
from petsc4py import PETSc

from . import __version__
from .assembly.assembler import Assembler
from .io import boundary
from .io import restart as restart_io
from .io.lock import ResultsLock
from .io.output import write_run_json
from .io.sequence import AnalysisSequence
from .single_run import INPUT_ERRORS, RunFailed, prepare, results_folder, scene_names, set_up, solve, warn
from .solvers import options

__all__ = ["Carry", "SequenceStep", "StoredCarry", "run_sequence"]

# what a finished analysis' scene may differ in when a restart counts it as done: what it
# wrote and how (title, output, PETSc options), nothing of the model, the loads or the analysis
DONE_MAY_CHANGE = ("title", "output.", "petsc.")


class Carry:
    """What an analysis of a sequence leaves the next: the coordinates (and the reference
    geometry they are on), the velocities, the committed plastic history and plastic work of
    each element block; this rank's parts."""

    def __init__(self, state: np.ndarray, reference: np.ndarray, velocity: np.ndarray, histories: list[np.ndarray],
                 work: list[float]) -> None:
        self.state, self.reference, self.velocity, self.histories, self.work = \
            state, reference, velocity, histories, work

    @classmethod
    def left_by(cls, r: Any) -> "Carry":
        """What the set-up and solved run r (single_run.set_up) leaves."""
        last = r.observer.last
        changes = r.kind.changes_state and last is not None
        asm = r.asm
        state = (last.state if changes else asm.start).getArray(readonly=True).copy()
        # the velocities: a dynamic analysis' last; a static one ends at rest; a modal or
        # buckling analysis changes nothing
        problem = getattr(r.kind, "problem", None)
        velocity = (problem.v.getArray(readonly=True).copy() if problem is not None
                    else asm.start_velocity.copy() if not r.kind.changes_state else np.zeros_like(state))
        return cls(state, asm.X0.getArray(readonly=True).copy(), velocity,
                   [lb.history_state().copy() for lb in asm.blocks], [lb.work_plastic for lb in asm.blocks])

    @classmethod
    def read(cls, stored: boundary.Boundary, asm: Assembler) -> "Carry":
        """A Carry from a boundary checkpoint (written on any rank count), in the parts of
        asm's partition; the plastic work, a sum over elements, whole on rank 0."""
        cp = stored.checkpoint
        n = asm.start.getLocalSize()
        work = cp.read("work_plastic", None)
        if work.size != len(asm.blocks):
            raise restart_io.RestartError(f"the boundary checkpoint holds {work.size} element blocks, the scene "
                                          f"{len(asm.blocks)}")
        first = asm.comm.getRank() == 0
        return cls(cp.read("state", n), cp.read("reference", n), cp.read("velocity", n),
                   [cp.read(f"history_{i}", lb.history_state().size) for i, lb in enumerate(asm.blocks)],
                   [float(w) if first else 0.0 for w in work])

    def apply(self, asm: Assembler) -> None:
        # (an imperfection from an analysis before: the state moves with the reference it is on)
        shifted = self.state + (asm.X0.getArray(readonly=True) - self.reference)
        asm.start.setArray(shifted)
        asm.start_velocity = self.velocity.copy()
        for lb, history, work in zip(asm.blocks, self.histories, self.work):
            lb.restore_history(history, work)

    def chunks(self, comm: Any) -> dict[str, np.ndarray]:
        """This rank's parts of the carried arrays in the global order (io/boundary.py); the
        plastic work per block summed over the ranks, on rank 0."""
        first = comm.getRank() == 0
        work = np.asarray(comm.tompi4py().allreduce(np.asarray(self.work, dtype=float)), dtype=float)
        out = {"state": self.state, "reference": self.reference, "velocity": self.velocity,
               "work_plastic": work if first else np.zeros(0)}
        for i, history in enumerate(self.histories):
            out[f"history_{i}"] = history
        return out


class StoredCarry:
    """A boundary checkpoint as the state the next analysis starts from: apply(asm) reads it
    in asm's partition (Carry.read) and applies it as a Carry."""

    def __init__(self, stored: boundary.Boundary) -> None:
        self.stored = stored

    def apply(self, asm: Assembler) -> None:
        Carry.read(self.stored, asm).apply(asm)


class SequenceStep:
    """One analysis of a sequence as the runner's scene (api.Scene's members)."""

    def __init__(self, raw: dict[str, Any], validated: dict[str, Any], name: str) -> None:
        self.raw, self.validated, self.name = raw, validated, name


def _fingerprint(scene: dict[str, Any], top: Path) -> dict[str, Any]:
    """An analysis' scene as a restart compares it (DONE_MAY_CHANGE left out), an imperfection
    read from the sequence's own folder named relative to it (the folder may move)."""
    flat = restart_io.scene_fingerprint(scene, DONE_MAY_CHANGE)
    inside = str(top) + "/"
    return {k: ("<sequence>/" + v[len(inside):] if k.endswith(".from") and isinstance(v, str)
                and v.startswith(inside) else v) for k, v in flat.items()}


def _canonical(fingerprint: dict[str, Any]) -> dict[str, Any]:
    """A fingerprint as its JSON reads back (tuples as lists, other values as strings)."""
    return dict(json.loads(json.dumps(fingerprint, default=str)))


def _check_done(stored: boundary.Boundary, sequence: AnalysisSequence, fingerprints: list[dict[str, Any]],
                top: Path) -> None:
    """RestartError unless the analyses up to the boundary are the ones that ran, unchanged."""
    if stored.after >= len(sequence.names) or sequence.names[stored.after] != stored.name:
        now = sequence.names[stored.after] if stored.after < len(sequence.names) else "(none)"
        raise restart_io.RestartError(f"--restart {top}: the boundary checkpoint follows analysis "
                                      f"{stored.after + 1}, {stored.name!r}; the scene's analysis {stored.after + 1} "
                                      f"is {now!r} (analyses before the boundary cannot be renamed or removed)")
    for k in range(stored.after + 1):
        old, new = _canonical(stored.fingerprints[k]), _canonical(fingerprints[k])
        if old != new:
            changed = sorted(key for key in set(old) | set(new) if old.get(key, "(absent)") != new.get(key, "(absent)"))
            shown = ", ".join(f"{key} (then {old.get(key, '(absent)')!r}, now {new.get(key, '(absent)')!r})"
                              for key in changed[:4]) + (f" and {len(changed) - 4} more" if len(changed) > 4 else "")
            raise restart_io.RestartError(
                f"--restart {top}: the analysis {sequence.names[k]!r} finished with another scene: it differs in "
                f"{shown}; an analysis before the boundary may change only title, output.* and petsc.* (rerun "
                "the sequence from the start to change the others)")


def _resume_of(top: Path, sequence: AnalysisSequence, comm: Any) -> tuple[Optional[boundary.Boundary], int]:
    """(the boundary --restart continues from, or None: from the start; the first analysis
    to run), with the loads' carried factors restored into the sequence."""
    stored = boundary.load(top, comm)
    if stored is None:
        first_dynamic = sequence.types[0] == "dynamic" and (top / sequence.names[0] / "restart" / "state.json").exists()
        if not first_dynamic:
            raise restart_io.RestartError(f"--restart {top}: no analysis of the sequence finished and none left a "
                                          f"checkpoint ({top / boundary.FOLDER} has none): run it again from the "
                                          "start")
        return None, 0
    if not sequence.restore_factors(stored.after, stored.factors):
        stored.close()
        raise restart_io.RestartError(f"--restart {top}: the analyses up to {stored.name!r} had "
                                      f"{len(stored.factors)} loads, the scene gives them "
                                      f"{len(sequence.factors_through(stored.after))}")
    if stored.after == len(sequence.names) - 1:
        stored.close()
        raise restart_io.RestartError(f"--restart {top}: the sequence finished (its last analysis, "
                                      f"{stored.name!r}, is done): nothing to continue (append an [[analysis]] "
                                      "to the scene to go on from where it ended)")
    return stored, stored.after + 1


def run_sequence(scene_file: Any, raw: dict[str, Any], out_dir: Optional[Union[str, Path]], log: Callable[..., None],
                 restart: Optional[Union[str, Path]], step_limit: Optional[int]) -> Path:
    """Run a scene's [[analysis]] tables in order (io/sequence.py), each in a subfolder of
    the results folder named after it, each from the state the one before left; the
    folder's run.json lists their outcomes.  Every analysis is validated before the first
    runs; a failed or unfinished one ends the sequence (its RunFailed raised, the folder's
    run.json written first).  Options -NAME_xxx reach the analysis NAME as -xxx.
    restart: the sequence's results folder, continued after its last boundary."""
    comm = PETSc.COMM_WORLD
    name, label = scene_names(scene_file)
    sequence = AnalysisSequence(raw, file=name)
    top = results_folder(name, out_dir, restart)
    if restart is not None and not top.is_dir():
        raise restart_io.RestartError(f"--restart {restart}: no such results folder")
    sequence.results = top
    stored, start = _resume_of(top, sequence, comm) if restart is not None else (None, 0)
    try:
        steps = sequence.validate_all()
        fingerprints = [_fingerprint(scene, top) for _, scene in steps]
        if stored is not None:
            _check_done(stored, sequence, fingerprints, top)
        # bad input anywhere is refused before anything runs: each analysis' model built once
        # here (a mesh that cannot be built, a selector that matches nothing; not those whose
        # geometry takes a mode an earlier analysis writes), the PETSc options checked
        for k in range(start, len(steps)):
            if not sequence.reads_results(k) or k == start:
                prepare(SequenceStep(*steps[k], name))
        options.check_database(steps[start][1]["petsc"], name)
        lock = ResultsLock(top, comm, command=f"run {label}" + (f" --restart {restart}" if restart else ""),
                           log=warn).acquire()
    except BaseException:
        if stored is not None:
            stored.close()
        raise
    outcomes: list[dict[str, Any]] = [_outcome_of(top / sequence.names[k], sequence.names[k], sequence.types[k], comm)
                                      for k in range(start)]
    carry: Any = StoredCarry(stored) if stored is not None else None
    failure: Optional[BaseException] = None
    t0 = time.perf_counter()
    try:
        if restart is None:
            boundary.clear(top, comm)
        for k in range(start, len(sequence.names)):
            aname = sequence.names[k]
            step = SequenceStep(*sequence.validated(k), name)     # (the carried loads' factors now known)
            resumed = (restart is not None and k == start and sequence.types[k] == "dynamic"
                       and (top / aname / "restart" / "state.json").exists())
            log(f"analysis {k + 1} of {len(sequence.names)}: {aname} ({sequence.types[k]})"
                + (" continued from its checkpoint" if resumed else ""))
            PETSc.Log.begin()
            stages = PETSc.Log.Stage(f"ANCF setup {aname}"), PETSc.Log.Stage(f"ANCF solve {aname}")
            t_start = time.perf_counter()
            with options.OptionsScope() as scope:
                prefix = f"{aname}_"
                scope.override({key[len(prefix):]: value for key, value in PETSc.Options().getAll().items()
                                if key.startswith(prefix)})
                stages[0].push()
                try:
                    r = (set_up(step, None, (), top / aname, scope, log, carry=carry) if resumed
                         else set_up(step, top / aname, (), None, scope, log, carry=carry))
                finally:
                    stages[0].pop()
                    if isinstance(carry, StoredCarry):
                        carry.stored.close()
                try:
                    solve(r, step, stages, t_start, log, step_limit)
                except (RunFailed, *INPUT_ERRORS) as err:
                    failure = err
                finally:
                    r.lock.release()
            outcomes.append(_outcome_of(top / aname, aname, sequence.types[k], comm))
            if failure is not None or not outcomes[-1]["finished"]:
                break
            last = r.observer.last
            sequence.end_of(k, r.scene, last.load_factor if last is not None else 0.0)
            carry = Carry.left_by(r)
            boundary.save(top, comm, k, aname, carry.chunks(comm), sequence.factors_through(k),
                          fingerprints[:k + 1], r.output.capture)
    except INPUT_ERRORS:
        if not outcomes:                   # the first analysis refused: nothing written
            lock.release(remove_empty_dir=True)
        raise
    finally:
        if outcomes or lock.held:
            _sequence_record(top, label, raw, sequence, outcomes, t0, comm, stored)
            lock.release()
    if failure is not None:
        raise failure
    return top


def _sequence_record(top: Path, label: str, raw: dict[str, Any], sequence: AnalysisSequence,
                     outcomes: list[dict[str, Any]], t0: float, comm: Any, stored: Optional[boundary.Boundary]) -> None:
    """The sequence folder's run.json: each analysis' outcome, the first failure's status."""
    status = next((o["exit_status"] for o in outcomes if o["exit_status"]), 0 if outcomes else 4)
    done = len(outcomes) == len(sequence.names) and all(o["finished"] for o in outcomes)
    last = outcomes[-1] if outcomes else {"name": sequence.names[0], "reason": "the first analysis did not start"}
    info = {"version": __version__, "scene": label, "title": raw.get("title", ""), "ranks": comm.getSize(),
            "sequence": outcomes, "analyses": sequence.names, "exit_status": status,
            "converged": bool(outcomes) and all(o["converged"] for o in outcomes), "finished": done,
            "reason": (f"{len(outcomes)} of {len(sequence.names)} analyses; the last, {last['name']}: "
                       f"{last['reason']}"),
            "wall_time_s": time.perf_counter() - t0}
    if stored is not None:      # (the analyses before it kept their results; their times are in "sequence")
        info["restarted_after"] = stored.name
    if comm.getRank() == 0:
        write_run_json(top, info)


def _outcome_of(folder: Path, name: str, atype: str, comm: Any) -> dict[str, Any]:
    """An analysis' outcome from its run.json (rank 0 reads it, every rank gets it)."""
    out = None
    if comm.getRank() == 0:
        try:
            rec = json.loads((folder / "run.json").read_text())
            out = {"name": name, "type": atype, "folder": folder.name, "exit_status": rec.get("exit_status", 4),
                   "converged": bool(rec.get("converged", False)), "finished": bool(rec.get("finished", False)),
                   "reason": rec.get("reason", ""), "steps": rec.get("steps"), "wall_time_s": rec.get("wall_time_s")}
        except (OSError, ValueError):
            out = {"name": name, "type": atype, "folder": folder.name, "exit_status": 4, "converged": False,
                   "finished": False, "reason": "no run.json (the analysis did not start)"}
    return comm.tompi4py().bcast(out, root=0)
