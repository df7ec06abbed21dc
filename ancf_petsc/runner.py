"""Run a scene: validate, build, solve, write results (docs/scenes_contract.md).

prepare (scene → model, nothing written) → set_up: the assembler and the analysis
(analyses.py; settings it refuses are bad input), the probes and the output → the
observer (io/observers.py) → the analysis' solve inside a RunRecord, which writes the
outcome to run.json on every exit path (io/run_record.py).
"""
import sys
import time
from pathlib import Path
from typing import Any, Callable, Optional, Sequence, Union
from types import SimpleNamespace

import numpy as np
from petsc4py import PETSc

from . import __version__
from .analyses import analysis_for
from .assembly.assembler import Assembler
from .assembly.mechanism import free_rigid_motions
from .io import observers as obs
from .io import restart as restart_io
from .io.interrupt import StepBoundaryInterrupt
from .io.lock import FolderInUse, ResultsLock
from .io.output import Output, check_resumable, write_modes, write_run_json, write_table
from .io.run_record import RunFailed, RunRecord, record_internal_error  # noqa: F401 (RunFailed: runner.RunFailed)
from .io.scene import SceneError, load_scene, overridden, read_raw, scene_from_raw
from .io.sequence import AnalysisSequence, is_sequence
from .model import ModelError, build_model, check_memory, check_run_length
from .probes import Probes
from .solvers import options
from .solvers.records import AnalysisFailure

__all__ = ["INPUT_ERRORS", "Carry", "RunFailed", "STEP_FAILURES", "check", "prepare", "results_folder", "run",
           "run_sequence", "set_up", "solve"]

# errors in what the user gave (scene, overrides, checkpoint, PETSc options): exit 2, nothing written
INPUT_ERRORS = (SceneError, ModelError, restart_io.RestartError, options.SolverOptionError, FolderInUse)
# a step that could not be converged (every solver's failure derives from AnalysisFailure): exit 3
STEP_FAILURES = (AnalysisFailure,)


def _scene_names(scene_file: Any) -> tuple[str, str]:
    """(the name messages and the default results folder use, what run.json records) of a
    scene file's path or an api.Scene (anything with `raw` and `name`)."""
    if hasattr(scene_file, "raw"):
        return scene_file.name, scene_file.name
    return Path(scene_file).name, str(scene_file)


def prepare(scene_file: Any, overrides: Sequence[str] = ()) -> tuple[dict[str, Any], Any]:
    """Validate and build the model; nothing is written. scene_file: a path or an
    api.Scene. Returns (scene, model)."""
    name, _ = _scene_names(scene_file)
    if not hasattr(scene_file, "raw"):
        scene, _ = load_scene(scene_file, overrides)
    elif overrides:
        scene, _ = scene_from_raw(scene_file.raw, overrides, file=name)
    else:
        scene = scene_file.validated
    check_memory(scene, name)
    model = build_model(scene, name)
    check_run_length(scene, model, name, warn=_warn)
    return scene, model


def _check_supports(scene: dict[str, Any], asm: Assembler, name: str) -> None:
    """A static model whose supports leave a rigid motion free is refused before its first
    step, naming the motion (assembly/mechanism.py): its stiffness is singular.  Dynamics
    moves a free body (its mass resists the acceleration): nothing to refuse there."""
    if scene["analysis"].type in ("dynamic", "modal"):      # (modal: zero modes are reported as such)
        return
    free = free_rigid_motions(asm)
    if free:
        raise ModelError(f"{name}: fix: the supports leave a mechanism: {'; '.join(free)} (the stiffness does not "
                         "resist it, so no static equilibrium is unique): hold it with a [[fix]], a [[symmetry]] "
                         "plane or a joint to the ground")


def _warn(message: str) -> None:
    """A warning the user must see, --quiet or not (a skipped checkpoint): stderr, rank 0."""
    if PETSc.COMM_WORLD.getRank() == 0:
        print(f"ancf-petsc: warning: {message}", file=sys.stderr, flush=True)


def results_folder(scene_name: str, out_dir: Optional[Union[str, Path]], restart: Optional[Union[str, Path]]) -> Path:
    """The folder a run writes: --restart's, else --out, else results/<scene stem>.  --out
    beside --restart must name the same folder (a restart continues in place)."""
    if restart is not None:
        if out_dir is not None and Path(out_dir).resolve() != Path(restart).resolve():
            raise restart_io.RestartError(f"--out {out_dir} beside --restart {restart}: a restart continues in the "
                                          "folder of its checkpoint (copy the folder first to continue elsewhere)")
        return Path(restart)
    return Path(out_dir or Path("results") / Path(scene_name).stem)


def set_up(scene_file: Any, out_dir: Optional[Union[str, Path]], overrides: Sequence[str], restart: Optional[Union[str, Path]],
           scope: Any, log: Callable[..., None], carry: Optional["Carry"] = None) -> SimpleNamespace:
    """Everything a solve needs; bad input raises before anything is written, anything
    else is an internal error recorded in out_dir.  The results folder is locked
    (io/lock.py) from here on: the caller releases r.lock.  carry: the state an analysis
    before this one left (a sequence), which this one starts from."""
    scene, model = prepare(scene_file, overrides)
    comm = PETSc.COMM_WORLD
    name, label = _scene_names(scene_file)
    out_dir = results_folder(name, out_dir, restart)
    if restart is not None and not out_dir.is_dir():
        raise restart_io.RestartError(f"--restart {restart}: no such results folder")
    info = {"version": __version__, "scene": label, "title": scene["title"],
            "overrides": list(overrides), "ranks": comm.getSize(), "coordinates": model.ndofs,
            "elements": sum(len(b.dofs) for b in model.blocks)}
    options.scene_options(scene, scope)
    options.check_database(scene["petsc"], name)
    lock = ResultsLock(out_dir, comm, command=f"run {label}" + (f" --restart {restart}" if restart else ""),
                       log=_warn).acquire()
    resume = None
    try:
        fingerprint = restart_io.scene_fingerprint(scene) if scene["analysis"].type == "dynamic" else None
        resume = restart_io.load_for(restart, scene["analysis"], model, comm, _warn, fingerprint=fingerprint)
        asm = Assembler(model, comm)
        if carry is not None:
            carry.apply(asm)
        _check_supports(scene, asm, name)
        options.linear_solver_defaults(scope, asm.symmetric, unknowns=model.ndofs, ranks=comm.getSize(),
                                       saddle=scene["analysis"].type == "dynamic")
        kind = analysis_for(scene, model, asm, log, scope)
        probes = Probes(scene, model, asm)
        if resume is not None:
            check_resumable(out_dir, resume.meta, probes.names, comm)
            probes.restore(resume)
        output = Output(out_dir, asm, probes.names, comm, resume=resume.meta if resume else None,
                        flush_interval=scene["output"]["flush_interval"])
    except INPUT_ERRORS:
        if resume is not None:
            resume.close()
        lock.release(remove_empty_dir=True)
        raise
    except Exception as err:
        failure = record_internal_error(out_dir, err, comm, info)
        lock.release()
        raise failure from err
    except BaseException:           # a signal before the solve (cli.StartupInterrupt): nothing recorded
        lock.release(remove_empty_dir=True)
        raise
    return SimpleNamespace(scene=scene, model=model, out_dir=out_dir, info=info, resume=resume, asm=asm,
                           kind=kind, probes=probes, output=output, lock=lock, fingerprint=fingerprint)


def run(scene_file: Any, out_dir: Optional[Union[str, Path]] = None, overrides: Sequence[str] = (), quiet: bool = False,
        restart: Optional[Union[str, Path]] = None, step_limit: Optional[int] = None) -> Path:
    """Run a scene; restart = a result folder with a checkpoint to continue (dynamics);
    step_limit = stop (successfully, run.json "finished": false) after that many steps.
    The scene's PETSc options and the solvers' defaults are in the options database for
    this run only.

    Bad input raises SceneError / ModelError / RestartError / SolverOptionError before
    anything is written; a step that cannot be converged or an interrupt raises RunFailed
    after run.json records it; anything else raises InternalError after run.json and
    error.log record it."""
    t_start, comm = time.perf_counter(), PETSc.COMM_WORLD
    log = (lambda *a: None) if quiet or comm.getRank() else (lambda *a: print(*a, flush=True))
    raw = _raw_of(scene_file, overrides)
    if is_sequence(raw):
        return run_sequence(scene_file, raw, out_dir, log, restart, step_limit)
    PETSc.Log.begin()
    stages = PETSc.Log.Stage("ANCF setup"), PETSc.Log.Stage("ANCF solve")
    with options.OptionsScope() as scope:
        stages[0].push()
        try:
            r = set_up(scene_file, out_dir, overrides, restart, scope, log)
        finally:
            stages[0].pop()
        try:
            solve(r, scene_file, stages, t_start, log, step_limit)
        finally:
            r.lock.release()
    return r.out_dir


def solve(r: SimpleNamespace, scene_file: Any, stages: Any, t_start: float, log: Callable[..., None],
          step_limit: Optional[int]) -> None:
    """The solve of a set-up run (set_up), inside its RunRecord."""
    comm = PETSc.COMM_WORLD
    t_setup = time.perf_counter() - t_start
    log(f"ancf-petsc {__version__}: {r.scene['title'] or _scene_names(scene_file)[0]} | {r.model.ndofs} coordinates, "
        f"{r.info['elements']} elements, {comm.getSize()} rank(s) -> {r.out_dir}")
    interrupt = StepBoundaryInterrupt().install()
    observer, criterion, signal, limit = obs.for_run(r.scene, r.model, r.kind, r.output, r.probes, interrupt,
                                                     r.out_dir, log, step_limit, r.resume, r.fingerprint)
    with RunRecord(r.out_dir, r.info, r.output, observer, interrupt, stages, t_start, t_setup,
                   INPUT_ERRORS, STEP_FAILURES, r.resume, r.kind.work,
                   getattr(r.kind, "health", None)) as record:
        if r.resume is None:
            r.output.fields(r.asm.start, 0.0, 0.0)     # the start (the reference state) is field step 0
        r.observer = observer                          # (its last record: a sequence carries the state on)
        _, _, stopped = r.kind.solve(observer, r.resume)
        table = r.kind.table()
        if table is not None:                          # modes.csv, buckling.csv
            write_table(r.out_dir / table[0], table[1], table[2], comm)
        modes = r.kind.mode_vectors()
        if modes is not None:                          # modes.h5: the shapes an imperfection reads
            write_modes(r.out_dir / "modes.h5", modes[0], modes[1], r.scene["analysis"].type, r.model.ndofs, comm)
        extra = r.kind.record()
        if extra is not None:
            r.info[r.scene["analysis"].type] = extra
        record.outcome = record.outcome_of(r.kind, stopped, criterion, signal, limit)
    if comm.getRank() == 0:        # (--quiet too: the one line that says where the results are)
        steps, iterations = r.kind.counted
        print(f"done: {observer.steps} {steps}, {observer.iterations} {iterations}, "
              f"{r.info['wall_time_s']:.2f} s; results in {r.out_dir}", flush=True)


def check(scene_file: Any, overrides: Sequence[str] = ()) -> tuple[Any, int]:
    """Validate a scene (each analysis of a sequence) and build its model (the first
    analysis'): (model, the number of analyses); nothing is written."""
    raw = _raw_of(scene_file, overrides)
    if not is_sequence(raw):
        return prepare(scene_file, overrides)[1], 1
    name, _ = _scene_names(scene_file)
    steps = AnalysisSequence(raw, file=name).validate_all()
    _, model = prepare(_SequenceStep(*steps[0], name))
    return model, len(steps)


def _raw_of(scene_file: Any, overrides: Sequence[str]) -> dict[str, Any]:
    """The raw table of a scene file or api.Scene with the overrides applied (not validated)."""
    name, _ = _scene_names(scene_file)
    return overridden(scene_file.raw if hasattr(scene_file, "raw") else read_raw(scene_file), overrides, name)


class Carry:
    """What an analysis of a sequence leaves the next: the coordinates, the committed
    plastic history (and plastic work) of each element block, the velocities."""

    def __init__(self, r: SimpleNamespace) -> None:
        last = r.observer.last
        changes = r.kind.changes_state and last is not None
        asm = r.asm
        self.state: np.ndarray = (last.state.getArray(readonly=True).copy() if changes
                                  else asm.start.getArray(readonly=True).copy())
        self.reference = asm.X0.getArray(readonly=True).copy()     # the geometry the state is on
        self.histories = [lb.history_state().copy() for lb in asm.blocks]
        self.work = [lb.work_plastic for lb in asm.blocks]
        # the velocities: a dynamic analysis' last; a static one ends at rest; a modal or
        # buckling analysis changes nothing
        problem = getattr(r.kind, "problem", None)
        self.velocity: np.ndarray = (problem.v.getArray(readonly=True).copy() if problem is not None
                                     else asm.start_velocity.copy() if not r.kind.changes_state
                                     else np.zeros_like(self.state))

    def apply(self, asm: Assembler) -> None:
        # (an imperfection from an analysis before: the state moves with the reference it is on)
        shifted = self.state + (asm.X0.getArray(readonly=True) - self.reference)
        asm.start.setArray(shifted)
        asm.start_velocity = self.velocity.copy()
        for lb, history, work in zip(asm.blocks, self.histories, self.work):
            lb.restore_history(history, work)


class _SequenceStep:
    """One analysis of a sequence as the runner's scene (api.Scene's members)."""

    def __init__(self, raw: dict[str, Any], validated: dict[str, Any], name: str) -> None:
        self.raw, self.validated, self.name = raw, validated, name


def run_sequence(scene_file: Any, raw: dict[str, Any], out_dir: Optional[Union[str, Path]], log: Callable[..., None],
                 restart: Optional[Union[str, Path]], step_limit: Optional[int]) -> Path:
    """Run a scene's [[analysis]] tables in order (io/sequence.py), each in a subfolder of
    the results folder named after it, each from the state the one before left; the
    folder's run.json lists their outcomes.  Every analysis is validated before the first
    runs; a failed one ends the sequence (its RunFailed raised, the folder's run.json
    written first).  Options -NAME_xxx reach the analysis NAME as -xxx."""
    comm = PETSc.COMM_WORLD
    name, label = _scene_names(scene_file)
    if restart is not None:
        raise restart_io.RestartError(f"--restart {restart}: a sequence of analyses is not continued from a "
                                      "checkpoint yet (run it again)")
    sequence = AnalysisSequence(raw, file=name)
    top = results_folder(name, out_dir, None)
    sequence.results = top
    steps = sequence.validate_all()
    # bad input anywhere is refused before anything runs: each analysis' model built once here
    # (a mesh that cannot be built, a selector that matches nothing; not those whose geometry
    # takes a mode an earlier analysis writes), the PETSc options checked
    for k, (raw_k, scene) in enumerate(steps):
        if not sequence.reads_results(k):
            prepare(_SequenceStep(raw_k, scene, name))
    options.check_database(steps[0][1]["petsc"], name)
    lock = ResultsLock(top, comm, command=f"run {label}", log=_warn).acquire()
    outcomes: list[dict[str, Any]] = []
    carry: Optional[Carry] = None
    failure: Optional[BaseException] = None
    t0 = time.perf_counter()
    try:
        for k, aname in enumerate(sequence.names):
            step = _SequenceStep(*sequence.validated(k), name)     # (the carried loads' factors now known)
            log(f"analysis {k + 1} of {len(sequence.names)}: {aname} ({sequence.types[k]})")
            PETSc.Log.begin()
            stages = PETSc.Log.Stage(f"ANCF setup {aname}"), PETSc.Log.Stage(f"ANCF solve {aname}")
            t_start = time.perf_counter()
            with options.OptionsScope() as scope:
                prefix = f"{aname}_"
                scope.override({key[len(prefix):]: value for key, value in PETSc.Options().getAll().items()
                                if key.startswith(prefix)})
                stages[0].push()
                try:
                    r = set_up(step, top / aname, (), None, scope, log, carry=carry)
                finally:
                    stages[0].pop()
                try:
                    solve(r, step, stages, t_start, log, step_limit)
                except (RunFailed, *INPUT_ERRORS) as err:
                    failure = err
                finally:
                    r.lock.release()
            outcomes.append(_outcome_of(top / aname, aname, sequence.types[k], comm))
            if failure is not None:
                break
            last = r.observer.last
            sequence.end_of(k, r.scene, last.load_factor if last is not None else 0.0)
            carry = Carry(r)
    except INPUT_ERRORS:
        if not outcomes:                   # the first analysis refused: nothing written
            lock.release(remove_empty_dir=True)
        raise
    finally:
        if outcomes or lock.held:
            _sequence_record(top, label, raw, sequence, outcomes, t0, comm)
            lock.release()
    if failure is not None:
        raise failure
    return top


def _sequence_record(top: Path, label: str, raw: dict[str, Any], sequence: AnalysisSequence,
                     outcomes: list[dict[str, Any]], t0: float, comm: Any) -> None:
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
    if comm.getRank() == 0:
        write_run_json(top, info)


def _outcome_of(folder: Path, name: str, atype: str, comm: Any) -> dict[str, Any]:
    """An analysis' outcome from its run.json (rank 0 reads it, every rank gets it)."""
    import json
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
