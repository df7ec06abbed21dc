"""Run a scene: validate, build, solve, write results (SCENES.md)."""
import time
from pathlib import Path

from petsc4py import PETSc

from . import __version__
from .assembly.assembler import Assembler
from .io import restart as restart_io
from .io.interrupt import StepBoundaryInterrupt
from .io.output import Output
from .io.scene import SceneError, load_scene
from .model import ModelError, build_model, check_memory
from .probes import Probes
from .solvers import options
from .solvers.alpha2 import Alpha2
from .solvers.arclength import ArcLengthFailure, run_arclength
from .solvers.dynamic import DynamicFailure, run_dynamic
from .solvers.newtonal import run_newtonal
from .solvers.static import StepFailure, run_static

# errors in what the user gave (scene, overrides, checkpoint, PETSc options): exit 2, nothing written
INPUT_ERRORS = (SceneError, ModelError, restart_io.RestartError, options.SolverOptionError)


# exit statuses of `ancf-petsc run` (README, "What we promise"); run.json records the same
EXIT_OK, EXIT_INPUT, EXIT_STEP, EXIT_INTERNAL = 0, 2, 3, 4


class RunFailed(RuntimeError):
    """The analysis did not reach its end; results of finished steps are kept (exit 3)."""


class InternalError(RuntimeError):
    """An unexpected error (a bug, a PETSc error): run.json says so, the traceback is in
    `log` (exit 4)."""

    def __init__(self, message, log):
        super().__init__(message)
        self.log = log


def record_internal_error(out_dir, err, comm, info=None):
    """Write the traceback of `err` to OUT/error.log (rank r > 0: error.rank<r>.log) and,
    on rank 0, a run.json that says the run failed and why; returns the InternalError to
    raise.  Called on every path that did not end in a result or a reported failure, so
    that no crash is ever recorded as a success."""
    import traceback
    from .io.output import write_run_json
    rank = comm.getRank()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    log = out_dir / ("error.log" if rank == 0 else f"error.rank{rank}.log")
    log.write_text("".join(traceback.format_exception(err)))
    message = f"{type(err).__name__}: {err}".splitlines()[0] if str(err) else type(err).__name__
    if rank == 0:
        write_run_json(out_dir, {**(info or {}), "converged": False, "finished": False,
                                 "exit_status": EXIT_INTERNAL, "reason": f"internal error: {message}",
                                 "error_log": str(log)})
    return InternalError(message, log)


def _event_time(name, stages):
    """Seconds spent in a PETSc log event over our stages (max over ranks is not needed:
    rank 0 reports its own share; the ranks are balanced by construction)."""
    event = PETSc.Log.Event(name)
    return sum(event.getPerfInfo(stage=s.id)["time"] for s in stages)


def prepare(scene_file, overrides=()):
    """Validate and build the model; nothing is written. Returns (scene, model)."""
    scene, _ = load_scene(scene_file, overrides)
    check_memory(scene, Path(scene_file).name)
    model = build_model(scene, Path(scene_file).name)
    return scene, model


def run(scene_file, out_dir=None, overrides=(), quiet=False, restart=None, step_limit=None):
    """Run a scene; restart = a result folder with a checkpoint to continue (dynamics);
    step_limit = stop (successfully, run.json "finished": false) after that many steps.

    Exit paths (README, "What we promise"): bad input raises SceneError / ModelError /
    RestartError / SolverOptionError before anything is written; a step that cannot be
    converged or an interrupt raises RunFailed after run.json records it; anything else
    raises InternalError after run.json and error.log record it."""
    t_start = time.perf_counter()
    comm = PETSc.COMM_WORLD
    rank = comm.getRank()
    log = (lambda *a: None) if quiet or rank else (lambda *a: print(*a, flush=True))
    PETSc.Log.begin()
    stage_setup = PETSc.Log.Stage("ANCF setup")
    stage_solve = PETSc.Log.Stage("ANCF solve")
    stage_setup.push()
    try:
        scene, model = prepare(scene_file, overrides)
    finally:
        stage_setup.pop()
    analysis = scene["analysis"]
    out_dir = Path(restart or out_dir or Path("results") / Path(scene_file).stem)
    info = {"version": __version__, "scene": str(scene_file), "title": scene["title"],
            "overrides": list(overrides), "ranks": comm.getSize(), "coordinates": model.ndofs,
            "elements": sum(len(b.dofs) for b in model.blocks)}
    stage_setup.push()
    try:
        options.insert_defaults(scene["petsc"])
        if analysis["type"] == "static":
            options.insert_defaults({"snes_rtol": analysis["tolerance"], "snes_max_it": analysis["max_iterations"]})
        options.insert_solver_defaults(snes=analysis["type"] == "static" or analysis.get("integrator") == "alpha2")
        resume = None
        if restart is not None:
            if analysis["type"] != "dynamic":
                raise restart_io.RestartError("--restart continues dynamic runs")
            resume = restart_io.load(restart, comm, log=log)
            if resume.meta["coordinates"] != model.ndofs:
                raise restart_io.RestartError(f"--restart {restart}: the checkpoint has {resume.meta['coordinates']} "
                                              f"coordinates, this scene {model.ndofs}: not the same model")
            if resume.meta["integrator"] != analysis["integrator"]:
                raise restart_io.RestartError(f"--restart {restart}: the checkpoint is of integrator "
                                              f"{resume.meta['integrator']!r}, the scene asks for "
                                              f"{analysis['integrator']!r}")
        asm = Assembler(model, comm)
        # solvers whose settings can be refused (PETSc options) are built before anything is written
        alpha2 = Alpha2(asm, analysis) if analysis.get("integrator") == "alpha2" else None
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

    meta0 = resume.meta if resume else {"iterations": 0, "step": 0, "time": 0.0}
    state = {"iterations": meta0["iterations"], "steps": meta0["step"], "t0": meta0["time"],
             "clock": time.perf_counter(), "checkpoint_clock": time.perf_counter(), "limit_hit": False}
    first_step = state["steps"]

    def on_step(res, x, solver):
        state["iterations"] += res.iterations
        state["steps"] = res.step
        vals = probes.values(x, res.load_factor)
        output.history_row([res.step, res.load_factor, res.load_factor, res.iterations, *vals])
        if res.step % scene["output"]["every"] == 0 or res.load_factor >= 1.0 - 1e-12:
            output.fields(x, res.load_factor, res.load_factor)
        log(f"step {res.step:4d}  load factor {res.load_factor:.5f}  iterations {res.iterations:2d}  "
            + "  ".join(f"{n}={v:.6g}" for n, v in zip(probes.names, vals)))
        stop_if_interrupted()

    stages = scene["output"].get("stages")
    stage_next = [0]

    def reached_stage(vals):
        """True when the stage probe has reached one or more further stage values."""
        if not stages:
            return False
        values, v = stages["values"], vals[probes.names.index(stages["probe"])]
        sign = 1.0 if len(values) < 2 or values[1] > values[0] else -1.0
        hit = False
        while stage_next[0] < len(values) and \
                sign * (v - values[stage_next[0]]) >= -1e-9 * max(abs(values[stage_next[0]]), 1.0):
            stage_next[0] += 1
            hit = True
        return hit

    def on_increment(inc, x):
        state["iterations"] += inc.iterations
        state["steps"] = inc.step
        vals = probes.values(x, inc.load_factor)
        output.history_row([inc.step, inc.arc, inc.load_factor, inc.iterations, *vals])
        at_stage = reached_stage(vals)
        written = inc.step % scene["output"]["every"] == 0 or at_stage
        if written:
            output.fields(x, inc.arc, inc.load_factor)
        log(f"increment {inc.step:4d}  load factor {inc.load_factor:.5f}  arc {inc.arc:.4g}  iterations "
            f"{inc.iterations:2d}  " + "  ".join(f"{n}={v:.6g}" for n, v in zip(probes.names, vals)))
        stop = analysis["stop"]
        value = inc.load_factor if stop["probe"] == "load_factor" else vals[probes.names.index(stop["probe"])]
        done = value >= stop["above"] if "above" in stop else value <= stop["below"]
        if done and not written:
            output.fields(x, inc.arc, inc.load_factor)
        stop_if_interrupted()
        return done

    def on_time_step(st, ga):
        state["iterations"] += st.iterations
        state["steps"] = st.step
        lam = ga.groups[0][0](st.time) if ga.groups else 0.0
        vals = probes.values(ga.q, lam, dynamics=ga, time=st.time)
        output.history_row([st.step, st.time, lam, st.iterations, *vals])
        last = st.time >= analysis["t_end"] - 1e-12
        field_step = st.step % scene["output"]["every"] == 0 or last
        if field_step:
            output.fields(ga.q, st.time, lam)
        # a checkpoint (--restart continues from there) beside a field step, at most one per
        # output.checkpoint_interval seconds (decided on rank 0: the ranks' clocks differ);
        # always at the last step and at the step where a signal stops the run
        stopping = state["stop_known"] = interrupt.requested(comm)
        due = field_step and comm.tompi4py().bcast(
            time.perf_counter() - state["checkpoint_clock"] >= scene["output"]["checkpoint_interval"], root=0)
        if due or last or stopping:
            restart_io.save(out_dir, comm, {"step": st.step, "time": st.time, "next_dt": st.next_dt,
                                            "iterations": state["iterations"], "t_end": analysis["t_end"],
                                            "integrator": analysis["integrator"], "coordinates": model.ndofs,
                                            "steps_written": output.steps_written},
                            {**ga.checkpoint_chunks(), **probes.checkpoint_chunks()})
            state["checkpoint_clock"] = time.perf_counter()
        if st.step % max(1, scene["output"]["every"]) == 0:
            # progress on rank 0 (--quiet: none): step, time, iterations, estimated time left
            elapsed = time.perf_counter() - state["clock"]
            rate = (st.time - state["t0"]) / elapsed if elapsed > 0 else 0.0
            eta = (analysis["t_end"] - st.time) / rate if rate > 0 else float("nan")
            log(f"step {st.step:6d}  t = {st.time:.6g}  iterations {st.iterations:2d}  ETA {eta:7.1f} s  "
                + "  ".join(f"{n}={v:.6g}" for n, v in zip(probes.names, vals)))
        stop_if_interrupted()

    def stop_if_interrupted():
        # after a finished step, all ranks together (io/interrupt.py); the step limit
        # stops the same way (the solvers already handle the interrupt at step boundaries)
        if step_limit is not None and state["steps"] - first_step >= step_limit:
            state["limit_hit"] = True
            raise KeyboardInterrupt
        # (asked once per step: a checkpoint decision above may have asked already)
        if state.pop("stop_known") if "stop_known" in state else interrupt.requested(comm):
            raise KeyboardInterrupt

    outcome = None                 # (converged, finished, exit status, reason)
    unexpected = None
    stage_solve.push()
    interrupt = StepBoundaryInterrupt().install()
    try:
        if resume is None:
            output.fields(asm.X0, 0.0, 0.0)        # the reference state is field step 0
        if alpha2 is not None:
            alpha2.run(on_time_step, restart=resume)
            outcome = (True, True, EXIT_OK, "reached the end of the analysis")
        elif analysis["type"] == "dynamic":
            run_dynamic(analysis, asm, on_time_step, log=log, restart=resume)
            outcome = (True, True, EXIT_OK, "reached the end of the analysis")
        elif analysis["type"] == "static":
            run_static(analysis, asm, on_step, log=log)
            outcome = (True, True, EXIT_OK, "reached the end of the analysis")
        else:
            if analysis["driver"] == "petsc":
                _, _, stopped = run_newtonal(analysis, asm, on_increment, log=log)
            else:
                control, targets = None, []
                if analysis.get("control"):
                    probe = next(p for p in scene["probe"] if p["name"] == analysis["control"])
                    control = asm.mean_selector(model.node_sets[probe["name"]], "xyz".index(probe["quantity"][-1]))
                    if stages and stages["probe"] == probe["name"]:
                        # land on the stages exactly: cᵀx = value (+ cᵀX0 for a displacement u.*)
                        offset = control.dot(asm.X0) if probe["quantity"].startswith("u.") else 0.0
                        targets = [v + offset for v in stages["values"]]
                _, _, stopped = run_arclength(analysis, asm, on_increment, log=log, control=control,
                                              targets=targets)
            if not stopped:
                outcome = (False, False, EXIT_STEP, f"max_steps = {analysis['max_steps']} increments without "
                                                    f"reaching the stop criterion {analysis['stop']}")
            else:
                outcome = (True, True, EXIT_OK, f"reached the stop criterion {analysis['stop']}")
    except (StepFailure, ArcLengthFailure, DynamicFailure) as err:
        outcome = (False, False, EXIT_STEP, str(err))
    except INPUT_ERRORS as err:
        # found only once solving began (a checkpoint whose joints differ from the scene's)
        outcome = (False, False, EXIT_INPUT, str(err))
        unexpected = err
    except KeyboardInterrupt:
        if state["limit_hit"]:
            outcome = (True, False, EXIT_OK, f"stopped after {state['steps'] - first_step} step(s) as asked "
                                             f"(step_limit = {step_limit})")
        else:
            # Ctrl-C / SIGINT / SIGTERM: every finished step is already on disk; say so and stop
            outcome = (False, False, EXIT_STEP,
                       f"interrupted after step {state['steps']} ({interrupt.signal_name or 'SIGINT'})")
    except Exception as err:
        unexpected = err
    finally:
        interrupt.restore()
        stage_solve.pop()
        wall = time.perf_counter() - t_start
        log_stages = (stage_setup, stage_solve)
        # the factorisation (PCSetUp) is logged beside, not inside, KSPSolve
        t_asm, t_ksp, t_pc, t_out = (_event_time(n, log_stages) for n in ("ANCFAssembly", "KSPSolve", "PCSetUp",
                                                                           "ANCFOutput"))
        t_lin = t_ksp + t_pc
        info.update({"options": PETSc.Options().getAll(), "steps": state["steps"],
                     "iterations": state["iterations"], "wall_time_s": wall,
                     "timings_s": {"setup": t_setup, "assembly": t_asm, "linear_solve": t_lin, "output": t_out,
                                   "other": max(wall - t_setup - t_asm - t_lin - t_out, 0.0)}})
        output.close()
        if resume is not None:
            resume.close()
        if outcome is None:
            # an unexpected error, or a BaseException (SystemExit ...) passing through
            failure = record_internal_error(out_dir, unexpected or RuntimeError("the run was aborted"), comm, info)
        else:
            converged, finished, status, reason = outcome
            output.run_json({**info, "converged": converged, "finished": finished, "exit_status": status,
                             "reason": reason})
    if isinstance(unexpected, INPUT_ERRORS):
        raise unexpected
    if unexpected is not None:
        raise failure from unexpected
    converged, finished, status, reason = outcome
    if status != EXIT_OK:
        raise RunFailed(reason)
    log(f"done: {state['steps']} steps, {state['iterations']} Newton iterations, {wall:.2f} s; results in {out_dir}")
    return out_dir
