"""Run a scene: validate, build, solve, write results (SCENES.md)."""
import time
from pathlib import Path

from petsc4py import PETSc

from . import __version__
from .assembly.assembler import Assembler
from .io import restart as restart_io
from .io.interrupt import StepBoundaryInterrupt
from .io.output import Output
from .io.scene import load_scene
from .model import build_model
from .probes import Probes
from .solvers import options
from .solvers.alpha2 import Alpha2
from .solvers.arclength import ArcLengthFailure, run_arclength
from .solvers.dynamic import DynamicFailure, run_dynamic
from .solvers.newtonal import run_newtonal
from .solvers.static import StepFailure, run_static


class RunFailed(RuntimeError):
    """The analysis did not reach its end; results of finished steps are kept."""


def _event_time(name, stages):
    """Seconds spent in a PETSc log event over our stages (max over ranks is not needed:
    rank 0 reports its own share; the ranks are balanced by construction)."""
    event = PETSc.Log.Event(name)
    return sum(event.getPerfInfo(stage=s.id)["time"] for s in stages)


def prepare(scene_file, overrides=()):
    """Validate and build the model; nothing is written. Returns (scene, model)."""
    scene, _ = load_scene(scene_file, overrides)
    model = build_model(scene, Path(scene_file).name)
    return scene, model


def run(scene_file, out_dir=None, overrides=(), quiet=False, restart=None):
    """Run a scene; restart = a result folder with a checkpoint to continue (dynamics)."""
    t_start = time.perf_counter()
    comm = PETSc.COMM_WORLD
    rank = comm.getRank()
    log = (lambda *a: None) if quiet or rank else (lambda *a: print(*a, flush=True))
    PETSc.Log.begin()
    stage_setup = PETSc.Log.Stage("ANCF setup")
    stage_solve = PETSc.Log.Stage("ANCF solve")
    stage_setup.push()
    scene, model = prepare(scene_file, overrides)
    analysis = scene["analysis"]
    options.insert_defaults(scene["petsc"])
    if analysis["type"] == "static":
        options.insert_defaults({"snes_rtol": analysis["tolerance"], "snes_max_it": analysis["max_iterations"]})
    options.insert_solver_defaults(snes=analysis["type"] == "static" or analysis.get("integrator") == "alpha2")
    out_dir = Path(restart or out_dir or Path("results") / Path(scene_file).stem)
    resume = None
    if restart is not None:
        if analysis["type"] != "dynamic" or analysis["integrator"] != "generalized-alpha":
            raise restart_io.RestartError("--restart continues dynamic runs (integrator 'generalized-alpha')")
        meta, arrays = restart_io.load(restart, comm)
        resume = (arrays, meta)
    asm = Assembler(model, comm)
    probes = Probes(scene, model, asm)
    if resume is not None:
        probes.restore(resume[0])
    output = Output(out_dir, asm, probes.names, comm, resume=resume[1] if resume else None)
    t_setup = time.perf_counter() - t_start
    stage_setup.pop()
    log(f"ancf-petsc {__version__}: {scene['title'] or scene_file} | {model.ndofs} coordinates, "
        f"{sum(len(b.dofs) for b in model.blocks)} elements, {comm.getSize()} rank(s) -> {out_dir}")

    state = {"iterations": resume[1]["iterations"] if resume else 0, "steps": resume[1]["step"] if resume else 0,
             "t0": resume[1]["time"] if resume else 0.0, "clock": time.perf_counter()}
    stage_solve.push()
    if resume is None:
        output.fields(asm.X0, 0.0, 0.0)        # the reference state is field step 0
    stage_solve.pop()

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
        if st.step % scene["output"]["every"] == 0 or st.time >= analysis["t_end"] - 1e-12:
            output.fields(ga.q, st.time, lam)
            # a checkpoint beside every field step: --restart continues from here
            if analysis["integrator"] == "generalized-alpha":
                restart_io.save(out_dir, comm, {"step": st.step, "time": st.time, "next_dt": st.next_dt,
                                                "iterations": state["iterations"], "t_end": analysis["t_end"],
                                                "steps_written": output.steps_written},
                                {**ga.state_arrays(), **probes.state_arrays()})
        if st.step % max(1, scene["output"]["every"]) == 0:
            # progress on rank 0 (--quiet: none): step, time, iterations, estimated time left
            elapsed = time.perf_counter() - state["clock"]
            rate = (st.time - state["t0"]) / elapsed if elapsed > 0 else 0.0
            eta = (analysis["t_end"] - st.time) / rate if rate > 0 else float("nan")
            log(f"step {st.step:6d}  t = {st.time:.6g}  iterations {st.iterations:2d}  ETA {eta:7.1f} s  "
                + "  ".join(f"{n}={v:.6g}" for n, v in zip(probes.names, vals)))
        stop_if_interrupted()

    def stop_if_interrupted():
        # after a finished step, all ranks together (io/interrupt.py)
        if interrupt.requested(comm):
            raise KeyboardInterrupt

    converged, reason = True, "reached the end of the analysis"
    stage_solve.push()
    interrupt = StepBoundaryInterrupt().install()
    try:
        if analysis["type"] == "dynamic" and analysis["integrator"] == "alpha2":
            Alpha2(asm, analysis).run(on_time_step)
        elif analysis["type"] == "dynamic":
            run_dynamic(analysis, asm, on_time_step, log=log, restart=resume)
        elif analysis["type"] == "static":
            run_static(analysis, asm, on_step, log=log)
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
                converged, reason = False, f"max_steps = {analysis['max_steps']} increments without reaching " \
                                           f"the stop criterion {analysis['stop']}"
            else:
                reason = f"reached the stop criterion {analysis['stop']}"
    except (StepFailure, ArcLengthFailure, DynamicFailure) as err:
        converged, reason = False, str(err)
    except KeyboardInterrupt:
        # Ctrl-C / SIGINT: every finished step is already on disk; say so and stop
        converged, reason = False, f"interrupted after step {state['steps']} ({interrupt.signal_name or 'SIGINT'})"
    finally:
        interrupt.restore()
        stage_solve.pop()
        wall = time.perf_counter() - t_start
        stages = (stage_setup, stage_solve)
        # the factorisation (PCSetUp) is logged beside, not inside, KSPSolve
        t_asm, t_ksp, t_pc, t_out = (_event_time(n, stages) for n in ("ANCFAssembly", "KSPSolve", "PCSetUp",
                                                                       "ANCFOutput"))
        t_lin = t_ksp + t_pc
        opts = PETSc.Options().getAll()
        output.run_json({
            "version": __version__, "scene": str(scene_file), "title": scene["title"],
            "overrides": list(overrides), "options": opts, "ranks": comm.getSize(),
            "coordinates": model.ndofs, "elements": sum(len(b.dofs) for b in model.blocks),
            "steps": state["steps"], "iterations": state["iterations"],
            "converged": converged, "reason": reason,
            "wall_time_s": wall,
            "timings_s": {"setup": t_setup, "assembly": t_asm, "linear_solve": t_lin, "output": t_out,
                          "other": max(wall - t_setup - t_asm - t_lin - t_out, 0.0)},
        })
        output.close()
    if not converged:
        raise RunFailed(reason)
    log(f"done: {state['steps']} steps, {state['iterations']} Newton iterations, {wall:.2f} s; results in {out_dir}")
    return out_dir
