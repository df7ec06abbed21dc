"""Run a scene: validate, build, solve, write results (SCENES.md).

prepare (scene → model, nothing written) → the assembler and the analysis (analyses.py;
settings it refuses are bad input) → the output and the observer (io/observers.py) →
the analysis' solve → the outcome in run.json (io/run_record.py).
"""
import time
from pathlib import Path

from petsc4py import PETSc

from . import __version__
from .analyses import analysis_for
from .assembly.assembler import Assembler
from .io import observers as obs
from .io import restart as restart_io
from .io.interrupt import StepBoundaryInterrupt
from .io.output import Output
from .io.run_record import EXIT_INPUT, EXIT_OK, EXIT_STEP, RunFailed, record_internal_error, timings
from .io.scene import SceneError, load_scene
from .model import ModelError, build_model, check_memory
from .probes import Probes
from .solvers import options
from .solvers.arclength import ArcLengthFailure
from .solvers.dynamic import DynamicFailure
from .solvers.static import StepFailure

# errors in what the user gave (scene, overrides, checkpoint, PETSc options): exit 2, nothing written
INPUT_ERRORS = (SceneError, ModelError, restart_io.RestartError, options.SolverOptionError)
STEP_FAILURES = (StepFailure, ArcLengthFailure, DynamicFailure)


def prepare(scene_file, overrides=()):
    """Validate and build the model; nothing is written. Returns (scene, model)."""
    scene, _ = load_scene(scene_file, overrides)
    check_memory(scene, Path(scene_file).name)
    model = build_model(scene, Path(scene_file).name)
    return scene, model


def run(scene_file, out_dir=None, overrides=(), quiet=False, restart=None, step_limit=None):
    """Run a scene (see _run); the scene's PETSc options and the solvers' defaults are in
    the options database for this run only."""
    with options.OptionsScope() as scope:
        return _run(scene_file, out_dir, overrides, quiet, restart, step_limit, scope)


def _run(scene_file, out_dir, overrides, quiet, restart, step_limit, scope):
    """Run a scene; restart = a result folder with a checkpoint to continue (dynamics);
    step_limit = stop (successfully, run.json "finished": false) after that many steps.

    Bad input raises SceneError / ModelError / RestartError / SolverOptionError before
    anything is written; a step that cannot be converged or an interrupt raises RunFailed
    after run.json records it; anything else raises InternalError after run.json and
    error.log record it."""
    t_start = time.perf_counter()
    comm = PETSc.COMM_WORLD
    log = (lambda *a: None) if quiet or comm.getRank() else (lambda *a: print(*a, flush=True))
    PETSc.Log.begin()
    stage_setup, stage_solve = PETSc.Log.Stage("ANCF setup"), PETSc.Log.Stage("ANCF solve")
    stage_setup.push()
    try:
        scene, model = prepare(scene_file, overrides)
        out_dir = Path(restart or out_dir or Path("results") / Path(scene_file).stem)
        info = {"version": __version__, "scene": str(scene_file), "title": scene["title"],
                "overrides": list(overrides), "ranks": comm.getSize(), "coordinates": model.ndofs,
                "elements": sum(len(b.dofs) for b in model.blocks)}
        try:
            options.scene_options(scene, scope)
            resume = restart_io.load_for(restart, scene["analysis"], model, comm, log)
            asm = Assembler(model, comm)
            kind = analysis_for(scene, model, asm, log, scope)
            probes = Probes(scene, model, asm)
            if resume is not None:
                probes.restore(resume)
            output = Output(out_dir, asm, probes.names, comm, resume=resume.meta if resume else None)
        except INPUT_ERRORS:
            raise
        except Exception as err:
            raise record_internal_error(out_dir, err, comm, info) from err
    finally:
        stage_setup.pop()
    t_setup = time.perf_counter() - t_start
    log(f"ancf-petsc {__version__}: {scene['title'] or scene_file} | {model.ndofs} coordinates, "
        f"{info['elements']} elements, {comm.getSize()} rank(s) -> {out_dir}")

    interrupt = StepBoundaryInterrupt().install()
    observer, criterion, signal, limit = obs.for_run(scene, model, kind, output, probes, interrupt, out_dir, log,
                                                     step_limit, resume)
    outcome, unexpected = None, None            # outcome: (converged, finished, exit status, reason)
    stage_solve.push()
    try:
        if resume is None:
            output.fields(asm.X0, 0.0, 0.0)        # the reference state is field step 0
        _, _, stopped = kind.solve(observer, resume)
        if limit is not None and limit.reached:
            outcome = (True, False, EXIT_OK, f"stopped after {limit.limit} step(s) as asked (step_limit = "
                                             f"{limit.limit})")
        elif signal.requested:
            outcome = (False, False, EXIT_STEP, f"interrupted after step {observer.steps} ({interrupt.signal_name})")
        else:
            finished, reason = kind.finished(stopped, criterion)
            outcome = (finished, finished, EXIT_OK if finished else EXIT_STEP, reason)
    except STEP_FAILURES as err:
        outcome = (False, False, EXIT_STEP, str(err))
    except INPUT_ERRORS as err:                # found once solving began (a checkpoint's joints)
        outcome, unexpected = (False, False, EXIT_INPUT, str(err)), err
    except KeyboardInterrupt:                  # a second Ctrl-C: at once
        outcome = (False, False, EXIT_STEP, f"interrupted after step {observer.steps} "
                                            f"({interrupt.signal_name or 'SIGINT'})")
    except Exception as err:
        unexpected = err
    finally:
        interrupt.restore()
        stage_solve.pop()
        wall = time.perf_counter() - t_start
        info.update({"options": PETSc.Options().getAll(), "steps": observer.steps,
                     "iterations": observer.iterations, "wall_time_s": wall,
                     "timings_s": timings(wall, t_setup, (stage_setup, stage_solve))})
        output.close()
        if resume is not None:
            resume.close()
        if outcome is None:        # an unexpected error, or a BaseException (SystemExit ...) passing through
            failure = record_internal_error(out_dir, unexpected or RuntimeError("the run was aborted"), comm, info)
        else:
            output.run_json({**info, "converged": outcome[0], "finished": outcome[1], "exit_status": outcome[2],
                             "reason": outcome[3]})
    if isinstance(unexpected, INPUT_ERRORS):
        raise unexpected
    if unexpected is not None:
        raise failure from unexpected
    if outcome[2] != EXIT_OK:
        raise RunFailed(outcome[3])
    log(f"done: {observer.steps} steps, {observer.iterations} Newton iterations, {wall:.2f} s; results in {out_dir}")
    return out_dir
