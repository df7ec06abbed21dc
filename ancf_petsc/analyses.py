"""The analysis types of a scene (`analysis.type`, and the integrator of dynamics): how each
is built, run, reported and judged.  The runner looks them up in ANALYSES; a new analysis
type is one class here with the same four members, and its key.

Each class is built before anything is written (so that a refused setting is bad input)
and holds its solver (`self.solver`, a solvers/problem.Solver built once from the problem
and the settings); `solve(observer, resume)` runs it the same way for every analysis and
returns (steps, iterations, stopped by the observer); `is_last(record)` says whether a step
is the analysis' last (its fields are always written), `progress(record, values, names)` is
the progress line, and `finished(stopped, criterion)` whether the run reached its end.
"""
import time
from dataclasses import replace
from functools import partial
from typing import Any, Callable, Optional, Sequence, cast

from .solvers.alpha2 import Alpha2
from .solvers.arclength import (DISSIPATION_SHARE_DEFAULT, PLASTIC_INCREMENT_OF_YIELD, CrisfieldArcLength, PathHealth,
                                StopTarget)
from .assembly.eigen import EigenOperators, element_frequency_bound
from .assembly.mechanism import singular_start
from .solvers.dynamic import DynamicProblem, GeneralizedAlphaSolver
from .solvers.eigen import BucklingSolver, ModalSolver
from .solvers.newtonal import NewtonAL
from .solvers.problem import Checkpoint, Solver
from .solvers.records import Observer, StepRecord
from .solvers.reuse import Work
from .solvers.static import StaticNewton

__all__ = ["ANALYSES", "ArcLength", "Buckling", "Dynamic", "DynamicAlpha2", "Modal", "Static", "analysis_for",
           "undamped_constraints_note"]


def _probes(values: Sequence[float], names: Sequence[str]) -> str:
    return "  ".join(f"{n}={v:.6g}" for n, v in zip(names, values))


def _eta(clock: Optional[float], fraction: float) -> float:
    """Seconds left if the rest goes as fast as the part done (fraction of the way)."""
    elapsed = time.perf_counter() - clock if clock is not None else 0.0
    return elapsed * (1.0 - fraction) / fraction if fraction > 0 else float("nan")


class Static:
    progress_every = 1
    counted = ("steps", "Newton iterations")      # what the run's summary line counts
    changes_state = True        # its last step is the state the next analysis of a sequence starts from
    reports_start = True        # its solver reports the start as step 0 (history.csv's row 0, field step 0)
    stop: Any = None                 # the arc length's stop criterion (scene analysis.stop)

    def __init__(self, scene: dict[str, Any], model: Any, assembler: Any, log: Callable[..., None],
                 options: Any) -> None:
        self.settings, self.asm, self.log = scene["analysis"], assembler, log
        self.work = Work()             # what the solve spends (run.json "work")
        self.clock: Optional[float] = None
        self.solver: Solver = StaticNewton(assembler, self.settings, log=log, work=self.work,
                                           singular=partial(singular_start, assembler))


    def solve(self, observer: Observer, resume: Optional[Checkpoint] = None) -> tuple[int, int, bool]:
        self.clock = time.perf_counter()                   # for the ETA
        return self.solver.run(observer, resume)

    def is_last(self, record: StepRecord) -> bool:
        return record.load_factor >= 1.0 - 1e-12

    def progress(self, record: StepRecord, values: Sequence[float], names: Sequence[str]) -> str:
        return (f"step {record.step:4d}  load factor {record.load_factor:.5f}  iterations {record.iterations:2d}  "
                f"ETA {_eta(self.clock, record.load_factor):7.1f} s  " + _probes(values, names))

    def finished(self, stopped: bool, criterion: Any) -> tuple[bool, str]:
        return not stopped, "reached the end of the analysis"

    def doubt(self) -> Optional[str]:
        """Why a result whose every step converged is still not to be trusted (exit 3), or None."""
        return None

    def table(self) -> Optional[tuple[str, Sequence[str], list[list[float]]]]:
        """(file name, columns, rows) of a table the analysis writes beside history.csv
        (modes.csv, buckling.csv), or None."""
        return None

    def record(self) -> Optional[dict[str, Any]]:
        """What the analysis adds to run.json under its type's name, or None."""
        return None

    def mode_vectors(self) -> Optional[tuple[list[Any], list[float]]]:
        """(each mode's owned coordinates, its eigenvalue: ω² or λ) for modes.h5, or None."""
        return None


def undamped_constraints_note(rho_inf: float, rigid_bodies: bool) -> Optional[str]:
    """What to say of generalized-α at ρ∞ = 1 on rigid bodies' index-3 constraints, or None.
    The trapezoidal limit damps nothing, and on the index-3 equations (normality, joints) it
    is weakly unstable (Cardona & Géradin 1989): measured on a slider-crank, the energy held
    to 2e-5 for about 2000 steps and then grew without bound (tests/test_body_joints.py;
    docs/theory/multibody.md)."""
    if rigid_bodies and rho_inf >= 1.0:
        return ("rho_inf = 1 leaves the rigid bodies' constraint modes undamped (index 3: weakly unstable, "
                "Cardona & Géradin 1989); the energy may grow after some thousand steps: rho_inf <= 0.95 damps them")
    return None


def _probe(scene: dict[str, Any], name: str) -> Optional[dict[str, Any]]:
    """The [[probe]] table named `name`, or None (load_factor is no table)."""
    return next((p for p in scene["probe"] if p["name"] == name), None)


def _selector(model: Any, assembler: Any, probe: dict[str, Any]) -> Any:
    """c with cᵀq = the mean of a u.*/r.* probe's component over its nodes."""
    return assembler.layout.mean_selector(model.node_sets[probe["name"]], "xyz".index(probe["quantity"][-1]))


class ArcLength(Static):
    def __init__(self, scene: dict[str, Any], model: Any, assembler: Any, log: Callable[..., None],
                 options: Any) -> None:
        super().__init__(scene, model, assembler, log, options)
        self.stop = self.settings.stop
        self.control, self.targets, self.monitor = None, [], None
        self.health = PathHealth()             # run.json "path"
        ours = self.settings.driver != "petsc"      # SNESNEWTONAL's fixed steps take no bound
        yield_strains = [b.material["yield_stress"] / b.material["E"] for b in model.blocks
                         if b.material["model"] == "j2"]
        if yield_strains and ours:
            # the default accuracy bounds of J2 paths (0 turns either off):
            # - the plastic strain increment, a fraction of the smallest yield strain (§5.2,
            #   bench/paths.md: the error at the stations grows with it, 1.4 % at 0.3 of the
            #   yield strain whatever the arc length, 3.3 % at 0.6; none: up to 15 %)
            # - the share of the work done that one increment dissipates (§5.2 24x24: the
            #   strain bound alone is 4.4 % off at w = 200 for arc lengths >= 8, with this
            #   0.5-0.8 %, bench/paths_dissipation.md)
            defaults = {}
            if self.settings.max_plastic_increment is None:
                defaults["max_plastic_increment"] = PLASTIC_INCREMENT_OF_YIELD * min(yield_strains)
            if self.settings.max_dissipation_share is None:
                defaults["max_dissipation_share"] = DISSIPATION_SHARE_DEFAULT
            self.settings = replace(self.settings, **defaults)
        probe = _probe(scene, self.stop["probe"])
        # the stop probe's value at the start: 0 for a displacement or the load factor,
        # else taken at the first increment (progress and ETA only)
        self.stop_start = 0.0 if probe is None or probe["quantity"].startswith("u.") else None
        direction = 1.0 if "above" in self.stop else -1.0
        target = self.stop.get("above", self.stop.get("below"))
        # the stop value the path lands on (linear in the unknowns: the load factor, a
        # displacement or position probe; others stop at the first increment past it)
        self.stop_target: Optional[StopTarget] = StopTarget(target, direction) if probe is None else None
        if probe is not None and probe["quantity"][:2] in ("u.", "r."):
            # the displacement the run is meant to drive: watched for retracing
            c = _selector(model, assembler, probe)
            self.monitor = (c, direction, probe["name"])
            offset = -c.dot(assembler.X0) if probe["quantity"].startswith("u.") else 0.0
            self.stop_target = StopTarget(target, direction, c, offset)
        self._last: Optional[tuple[int, float, Sequence[float]]] = None   # (step, λ, probe values)
        self._rising: Optional[bool] = None      # whether λ grew over the last increment
        control = self.settings.control
        if control and self.settings.driver != "petsc":
            probe = _probe(scene, control)
            assert probe is not None          # (the scene reader checked analysis.control)
            self.control = _selector(model, assembler, probe)
            stages = scene["output"].get("stages")
            if stages and stages["probe"] == control:
                # land on the stages exactly: cᵀx = value (+ cᵀX0 for a displacement u.*)
                offset = self.control.dot(assembler.X0) if probe["quantity"].startswith("u.") else 0.0
                self.targets = [v + offset for v in stages["values"]]
        if not ours:
            self.solver = NewtonAL(assembler, self.settings, log=log, work=self.work)
        else:
            self.solver = CrisfieldArcLength(assembler, self.settings, log=log, work=self.work, control=self.control,
                                             targets=self.targets, monitor=self.monitor, health=self.health,
                                             measures=assembler.measures, stop=self.stop_target,
                                             singular=partial(singular_start, assembler))

    def is_last(self, record: StepRecord) -> bool:
        return False           # the stop criterion ends it (Fields writes that step too)

    def solve(self, observer: Observer, resume: Optional[Checkpoint] = None) -> tuple[int, int, bool]:
        def watched(record: StepRecord) -> bool:
            stop = observer(record)
            self._note_limit_point(record, getattr(observer, "values", ()),
                                   getattr(getattr(observer, "probes", None), "names", ()))
            return stop
        return super().solve(watched, resume)

    def _note_limit_point(self, record: StepRecord, values: Sequence[float], names: Sequence[str]) -> None:
        """A load maximum or minimum (the load factor turned back) at the last step: run.json
        path.limit_points {increment, load_factor, kind, probes}."""
        if self._last is not None and record.load_factor != self._last[1]:
            rising = record.load_factor > self._last[1]
            if self._rising is not None and rising != self._rising:
                step, lam, at = self._last
                self.health.limit_points.append({"increment": step, "load_factor": lam,
                                                 "kind": "maximum" if self._rising else "minimum",
                                                 "probes": dict(zip(names, map(float, at)))})
            self._rising = rising
        self._last = (record.step, record.load_factor, list(values))

    def doubt(self) -> Optional[str]:
        return self.health.doubt()

    def stop_fraction(self, record: StepRecord, values: Sequence[float], names: Sequence[str]) -> float:
        """How far the stop probe is from its start to the stop value (0..1)."""
        name = self.stop["probe"]
        value = record.load_factor if name == "load_factor" else values[names.index(name)]
        if self.stop_start is None:
            self.stop_start = value
        target = self.stop.get("above", self.stop.get("below"))
        span = target - self.stop_start
        return min(max((value - self.stop_start) / span, 0.0), 1.0) if span else 1.0

    def progress(self, record: StepRecord, values: Sequence[float], names: Sequence[str]) -> str:
        f = self.stop_fraction(record, values, names)
        return (f"increment {record.step:4d}  load factor {record.load_factor:.5f}  arc {record.time:.4g}  "
                f"iterations {record.iterations:2d}  {self.stop['probe']} {100 * f:5.1f} % of the way  "
                f"ETA {_eta(self.clock, f):7.1f} s  " + _probes(values, names))

    def finished(self, stopped: bool, criterion: Any) -> tuple[bool, str]:
        if criterion.reached:
            note = self.health.note()
            return True, f"reached the stop criterion {self.stop}" + (f"; warning: {note}" if note else "")
        return False, f"max_steps = {self.settings.max_steps} increments without reaching the stop criterion " \
                      f"{self.stop}"


class Dynamic(Static):
    def __init__(self, scene: dict[str, Any], model: Any, assembler: Any, log: Callable[..., None],
                 options: Any) -> None:
        super().__init__(scene, model, assembler, log, options)
        # the integrators' shared state (mass matrix, loads, joints, q, q̇, λ), built once
        self.problem = DynamicProblem(assembler, self.settings)
        # the time step against the highest frequency (run.json dynamic.time_step): the
        # elements' bound, computed once (assembly/eigen.element_frequency_bound)
        self.omega_bound = element_frequency_bound(assembler)
        self.progress_every = max(1, scene["output"]["every"])
        # adaptive steps: fields at the times k·every·dt (the first step's grid), landed on
        self.field_interval: Optional[float] = (self.progress_every * self.settings.dt if self.settings.adaptive
                                                else None)
        self.t0 = 0.0
        self.solver = self.integrator()

    def integrator(self) -> Solver:
        """The integrator of the run's DynamicProblem (built once, in __init__)."""
        return GeneralizedAlphaSolver(self.problem, self.settings, log=self.log, work=self.work,
                                      renew_every=self.progress_every, output_interval=self.field_interval)

    def solve(self, observer: Observer, resume: Optional[Checkpoint] = None) -> tuple[int, int, bool]:
        self.clock, self.t0 = time.perf_counter(), resume.meta["time"] if resume else 0.0   # for the ETA
        return self.solver.run(observer, resume)

    def is_last(self, record: StepRecord) -> bool:
        return record.time >= self.settings.t_end - 1e-12

    def finished(self, stopped: bool, criterion: Any) -> tuple[bool, str]:
        done, reason = super().finished(stopped, criterion)
        notes = [undamped_constraints_note(self.settings.rho_inf, bool(self.asm.model.rigid_bodies)),
                 self.controller_warning()]
        return done, reason + "".join(f"; warning: {n}" for n in notes if n)

    def controller(self) -> Any:
        """The adaptive runs' step controller (solvers/step_control.StepController), or None."""
        return getattr(self.solver, "controller", None)

    def controller_warning(self) -> Optional[str]:
        c = self.controller()
        return c.warning() if c is not None else None

    def record(self) -> Optional[dict[str, Any]]:
        # run.json "dynamic": the time step against the model's frequencies.  20 steps a period
        # keep generalized-α's period error below ~1 % ((ω dt)²/12 at ω dt = 2π/20); modes
        # above resolved_frequency_hz are integrated but damped (ρ∞ < 1) or inaccurate
        dt = self.settings.dt
        out: dict[str, Any] = {"time_step": {"dt": dt, "omega_max_bound": self.omega_bound, "omega_max_dt": self.omega_bound * dt,
                              "resolved_frequency_hz": 1.0 / (20.0 * dt),
                              "note": "omega_max_bound: the largest element frequency, an upper bound of the "
                                      "model's highest (Irons & Treharne); modes up to resolved_frequency_hz get "
                                      "20 steps a period or more"}}
        c = self.controller()
        if c is not None:
            out["adaptive"] = c.summary()
        if self.work.out_of_core:     # the first matrix's in-core factorisation would not fit
            out["out_of_core"] = self.work.out_of_core
        return out

    def progress(self, record: StepRecord, values: Sequence[float], names: Sequence[str]) -> str:
        # step, time, iterations, estimated time left
        assert self.clock is not None          # (set when solve starts)
        elapsed = time.perf_counter() - self.clock
        rate = (record.time - self.t0) / elapsed if elapsed > 0 else 0.0
        eta = (self.settings.t_end - record.time) / rate if rate > 0 else float("nan")
        return (f"step {record.step:6d}  t = {record.time:.6g}  iterations {record.iterations:2d}  "
                f"ETA {eta:7.1f} s  " + _probes(values, names))


class DynamicAlpha2(Dynamic):
    def __init__(self, scene: dict[str, Any], model: Any, assembler: Any, log: Callable[..., None],
                 options: Any) -> None:
        self.options = options
        super().__init__(scene, model, assembler, log, options)

    def integrator(self) -> Solver:
        # TSALPHA2 takes its options now (the run's scope) and refuses a radius it cannot run
        return Alpha2(self.problem, self.settings, self.options, self.work, log=self.log,
                      output_interval=self.field_interval)

    def record(self) -> Optional[dict[str, Any]]:
        out = super().record()
        if out is not None and self.settings.adaptive:
            out["adaptive"] = cast(Alpha2, self.solver).adaptive_summary()
        return out


class Modal(Static):
    """Natural modes about the reference state (solvers/eigen.py): each mode is a "step" of
    history.csv and fields.h5 (step = mode number, time = frequency in Hz), the table of
    frequencies, generalized masses and participation factors is modes.csv."""
    table_name = "modes.csv"
    counted = ("modes", "SLEPc iterations")
    changes_state = False       # (its steps are mode shapes: the next analysis starts where it started)
    reports_start = False       # (the reference state is its field step 0; no history row)
    columns: tuple[str, ...] = ("mode", "eigenvalue", "omega", "frequency_hz", "generalized_mass", "participation_x",
               "participation_y", "participation_z", "effective_mass_x", "effective_mass_y", "effective_mass_z",
               "zero_mode", "relative_error")

    def __init__(self, scene: dict[str, Any], model: Any, assembler: Any, log: Callable[..., None],
                 options: Any) -> None:
        super().__init__(scene, model, assembler, log, options)
        self.operators = EigenOperators(assembler)
        # a modal analysis about the reference state: the scene's loads do not enter (run.json
        # and the log say so; a loaded state is a static analysis first, in a sequence)
        self.notes: list[str] = []
        # (loads left acting by an earlier analysis of a sequence come as held tables: they do,
        # through the state they hold and their load stiffness)
        own = [ld for ld in scene["load"] if ld["time_function"] == "constant"]
        if self.settings.type == "modal" and own:
            self.notes.append(f"the scene's {len(own)} load(s) do not enter a modal analysis (a loaded state "
                              "is a static analysis before it, in a sequence)")
            log(f"note: {self.notes[-1]}")
        self.eigen = self.eigensolver()
        self.solver: Solver = self.eigen

    def eigensolver(self) -> Any:
        return ModalSolver(self.operators, self.settings, self.log, self.work, self.asm.start)

    def is_last(self, record: StepRecord) -> bool:
        return True              # every mode's shape is a field step

    def progress(self, record: StepRecord, values: Sequence[float], names: Sequence[str]) -> str:
        row = self.eigen.report.rows[record.step - 1]
        kind = "  (zero mode)" if row.get("zero_mode") else ""
        return (f"mode {record.step:3d}  omega {row['omega']:.6g} rad/s  f {row['frequency_hz']:.6g} Hz  "
                f"relative error {row['relative_error']:.1e}{kind}")

    def finished(self, stopped: bool, criterion: Any) -> tuple[bool, str]:
        return not stopped, f"{len(self.eigen.report.rows)} modes"

    def table(self) -> Optional[tuple[str, Sequence[str], list[list[float]]]]:
        rows = [[k] + [r[c] for c in self.columns[1:]] for k, r in enumerate(self.eigen.report.rows, start=1)]
        return self.table_name, self.columns, rows

    def mode_vectors(self) -> Optional[tuple[list[Any], list[float]]]:
        key = "eigenvalue" if self.settings.type == "modal" else "load_factor"
        return self.eigen.report.vectors, [row[key] for row in self.eigen.report.rows]

    def record(self) -> Optional[dict[str, Any]]:
        # run.json "modal" / "buckling": the solver, its convergence and each mode's residual
        r = self.eigen.report
        return {"solver": r.solver, "problem_type": r.problem_type, "restarts": r.iterations,
                "converged": r.converged, "shift": r.target,
                "relative_errors": [row["relative_error"] for row in r.rows], "notes": self.notes}


class Buckling(Modal):
    """Linearized buckling loads of the scene's loads about the reference state: each mode a
    step (time = the load factor), buckling.csv their table."""
    table_name = "buckling.csv"
    columns = ("mode", "load_factor", "relative_error")

    def eigensolver(self) -> Any:
        return BucklingSolver(self.operators, self.settings, self.log, self.work, self.asm.start)

    def progress(self, record: StepRecord, values: Sequence[float], names: Sequence[str]) -> str:
        row = self.eigen.report.rows[record.step - 1]
        return f"mode {record.step:3d}  load factor {row['load_factor']:.6g}  relative error {row['relative_error']:.1e}"

    def finished(self, stopped: bool, criterion: Any) -> tuple[bool, str]:
        return not stopped, f"{len(self.eigen.report.rows)} buckling modes"


ANALYSES = {"static": Static, "arclength": ArcLength, "dynamic": Dynamic, "dynamic/alpha2": DynamicAlpha2,
            "modal": Modal, "buckling": Buckling}


def analysis_for(scene: dict[str, Any], model: Any, assembler: Any, log: Callable[..., None],
                 options: Any) -> Static:
    """The analysis of the scene; options: the run's OptionsScope (solvers add their
    defaults to it)."""
    a = scene["analysis"]
    key = "dynamic/alpha2" if a.type == "dynamic" and a.integrator == "alpha2" else a.type
    return ANALYSES[key](scene, model, assembler, log, options)
