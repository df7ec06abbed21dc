"""One analysis of a scene: validate, build, solve, write results (docs/scenes_contract.md).

prepare (scene → model, nothing written) → set_up: the assembler and the analysis
(analyses.py; settings it refuses are bad input), the probes and the output → the
observer (io/observers.py) → solve: the analysis' solve inside a RunRecord, which writes
the outcome to run.json on every exit path (io/run_record.py).  runner.run runs a scene
of one analysis through these; sequence_runner.py each analysis of a sequence.
"""
import sys
import time
from pathlib import Path
from typing import Any, Callable, Optional, Sequence, Union
from types import SimpleNamespace

from petsc4py import PETSc

from . import __version__
from .analyses import analysis_for
from .assembly.assembler import Assembler
from .assembly.mechanism import free_rigid_motions
from .io import observers as obs
from .io import restart as restart_io
from .io.interrupt import StepBoundaryInterrupt
from .io.lock import FolderInUse, ResultsLock
from .io.output import Output, check_resumable, write_modes, write_table
from .io.run_record import RunFailed, RunRecord, record_internal_error
from .io.scene import SceneError, load_scene, scene_from_raw
from .model import ModelError, build_model, check_memory, check_run_length
from .probes import Probes
from .solvers import options
from .solvers.factor_memory import CHECK_UNKNOWNS, ooc_directory, pattern_memory_refusal
from .solvers.saddle import eliminates_multipliers
from .solvers.records import AnalysisFailure

__all__ = ["INPUT_ERRORS", "RunFailed", "STEP_FAILURES", "prepare", "results_folder", "scene_names", "set_up", "solve",
           "warn"]

# errors in what the user gave (scene, overrides, checkpoint, PETSc options): exit 2, nothing written
INPUT_ERRORS = (SceneError, ModelError, restart_io.RestartError, options.SolverOptionError, FolderInUse)
# a step that could not be converged (every solver's failure derives from AnalysisFailure): exit 3
STEP_FAILURES = (AnalysisFailure,)


def scene_names(scene_file: Any) -> tuple[str, str]:
    """(the name messages and the default results folder use, what run.json records) of a
    scene file's path or an api.Scene (anything with `raw` and `name`)."""
    if hasattr(scene_file, "raw"):
        return scene_file.name, scene_file.name
    return Path(scene_file).name, str(scene_file)


def prepare(scene_file: Any, overrides: Sequence[str] = ()) -> tuple[dict[str, Any], Any]:
    """Validate and build the model; nothing is written. scene_file: a path or an
    api.Scene. Returns (scene, model)."""
    name, _ = scene_names(scene_file)
    if not hasattr(scene_file, "raw"):
        scene, _ = load_scene(scene_file, overrides)
    elif overrides:
        scene, _ = scene_from_raw(scene_file.raw, overrides, file=name)
    else:
        scene = scene_file.validated
    check_memory(scene, name)
    model = build_model(scene, name)
    check_run_length(scene, model, name, warn=warn)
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


def warn(message: str) -> None:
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
           scope: Any, log: Callable[..., None], carry: Any = None) -> SimpleNamespace:
    """Everything a solve needs; bad input raises before anything is written, anything
    else is an internal error recorded in out_dir.  The results folder is locked
    (io/lock.py) from here on: the caller releases r.lock.  carry: the state an analysis
    before this one left (a sequence: sequence_runner.Carry or StoredCarry, anything with
    apply(asm)), which this one starts from."""
    scene, model = prepare(scene_file, overrides)
    comm = PETSc.COMM_WORLD
    name, label = scene_names(scene_file)
    out_dir = results_folder(name, out_dir, restart)
    if restart is not None and not out_dir.is_dir():
        raise restart_io.RestartError(f"--restart {restart}: no such results folder")
    info = {"version": __version__, "scene": label, "title": scene["title"],
            "overrides": list(overrides), "ranks": comm.getSize(), "coordinates": model.ndofs,
            "elements": sum(len(b.dofs) for b in model.blocks)}
    options.scene_options(scene, scope)
    options.check_database(scene["petsc"], name)
    lock = ResultsLock(out_dir, comm, command=f"run {label}" + (f" --restart {restart}" if restart else ""),
                       log=warn).acquire()
    resume = None
    try:
        fingerprint = restart_io.scene_fingerprint(scene) if scene["analysis"].type == "dynamic" else None
        resume = restart_io.load_for(restart, scene["analysis"], model, comm, warn, fingerprint=fingerprint)
        asm = Assembler(model, comm)
        if carry is not None:
            carry.apply(asm)
        _check_supports(scene, asm, name)
        solver = _dynamics_linear_solver(scene["analysis"], asm, info, log)
        options.linear_solver_defaults(scope, asm.symmetric, unknowns=model.ndofs, ranks=comm.getSize(),
                                       saddle=scene["analysis"].type == "dynamic", iterative=solver == "iterative",
                                       out_of_core=solver == "out_of_core")
        kind = analysis_for(scene, model, asm, log, scope)
        probes = Probes(scene, model, asm)
        if resume is not None:
            check_resumable(out_dir, resume.meta, probes.names, comm)
            probes.restore(resume)
        output = Output(out_dir, asm, probes.names, comm, resume=resume.meta if resume else None,
                        flush_interval=scene["output"]["flush_interval"],
                        velocities=scene["analysis"].type == "dynamic")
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


def _dynamics_linear_solver(analysis: Any, asm: Assembler, info: dict, log: Callable[..., None]) -> str:
    """analysis.linear_solver of a dynamic analysis: "direct", "out_of_core" (MUMPS with its
    factors on disk, ICNTL(22) = 1) or "iterative" (whose defaults then apply), and run.json's
    `linear_solver` {choice, why}.  "auto" asks MUMPS' analysis of the structural pattern (the
    mass matrix's values) whether a factorisation would fit the memory, from
    factor_memory.CHECK_UNKNOWNS coordinates, unless -ksp_type / -pc_type chose already: in
    core where it fits, else out of core where that fits the memory and its factors the disk
    (the direct solver is the faster wherever it runs: bench/scale.md), else iterative."""
    if analysis.type != "dynamic":
        return "direct"
    choice = analysis.linear_solver
    why = "analysis.linear_solver"
    if options.linear_solver_given():
        # a preconditioner given that takes the structural block (saddle.py): the iterative
        # defaults fill in what the options leave (CG, the tolerance)
        given = PETSc.Options().getString("pc_type", "")
        iterative = eliminates_multipliers(given) if given else choice == "iterative"
        info["linear_solver"] = {"choice": "options", "why": "-ksp_type / -pc_type given"}
        return "iterative" if iterative and analysis.integrator != "alpha2" else "direct"
    if choice == "auto":
        choice, why = "direct", f"fewer than {CHECK_UNKNOWNS} coordinates"
        if analysis.integrator == "alpha2":
            why = "TSALPHA2: its SNES takes the whole saddle-point matrix"
        elif asm.model.ndofs >= CHECK_UNKNOWNS:
            A = asm.matrix_from_values(asm.with_held_diagonal(asm.mass_values(), 1.0))
            # the saddle-point matrix takes A's place, but the run still allocates three value
            # arrays on the pattern before its first factorisation (the mass values, the
            # iteration matrix's, the saddle system's): 24 bytes an entry of this rank's (at 10⁶
            # unknowns on 4 ranks 0.9 GB a rank, which the check at the first matrix then missed)
            reserve = 24.0 * asm.coo_pattern()[0].size / 2**20
            refusal, out_of_core = pattern_memory_refusal(A, cholesky=asm.symmetric, reserve_mb=reserve)
            A.destroy()
            choice, why = "direct", "MUMPS' estimate fits the memory"
            if out_of_core:
                choice, why = "out_of_core", out_of_core
                log(f"linear solver: direct, its factors out of core (MUMPS ICNTL(22) = 1, on disk in "
                    f"{ooc_directory()}), since {why}")
            elif refusal:
                choice, why = "iterative", refusal.split(": refused")[0]
                log(f"linear solver: iterative ({'CG, block Jacobi/ICC(0)' if asm.symmetric else 'GMRES, block Jacobi/ILU(0)'}), "
                    f"since {why}")
    info["linear_solver"] = {"choice": choice, "why": why}
    return choice


def solve(r: SimpleNamespace, scene_file: Any, stages: Any, t_start: float, log: Callable[..., None],
          step_limit: Optional[int]) -> None:
    """The solve of a set-up run (set_up), inside its RunRecord."""
    comm = PETSc.COMM_WORLD
    t_setup = time.perf_counter() - t_start
    log(f"ancf-petsc {__version__}: {r.scene['title'] or scene_names(scene_file)[0]} | {r.model.ndofs} coordinates, "
        f"{r.info['elements']} elements, {comm.getSize()} rank(s) -> {r.out_dir}")
    interrupt = StepBoundaryInterrupt().install()
    observer, criterion, signal, limit = obs.for_run(r.scene, r.model, r.kind, r.output, r.probes, interrupt,
                                                     r.out_dir, log, step_limit, r.resume, r.fingerprint)
    with RunRecord(r.out_dir, r.info, r.output, observer, interrupt, stages, t_start, t_setup,
                   INPUT_ERRORS, STEP_FAILURES, r.resume, r.kind.work,
                   getattr(r.kind, "health", None)) as record:
        if r.resume is None and not r.kind.reports_start:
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
