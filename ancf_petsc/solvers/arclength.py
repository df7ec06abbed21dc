"""Crisfield's cylindrical arc-length method (Li et al. §4.1, Eqs. 85-89).

Unknowns (q, λ) with R(q, λ) = 0 and the constraint Δqᵀ M Δq = Δl² on the increment
from the last converged state (A0 = 0: the load factor does not enter the norm; M is the
problem's diagonal metric).  Each iteration factors the tangent K once and back-solves
twice with the same factorisation (K δq_R = -R, K δq_F = v, v = -∂R/∂λ); the correction
δq = η δq_R + δλ δq_F with δλ a root of the constraint's quadratic.

- root choice: the root whose new increment makes the smallest angle with the current one
  (largest Δq_newᵀ M Δq_old);
- complex roots: Lam & Morley's pseudo line search, the largest η ∈ (0, 1] that makes the
  discriminant non-negative (it is a quadratic in η, non-negative at η = 0 where the
  current iterate satisfies the constraint);
- predictor: δq_F of the tangent at the converged state, δλ = ±Δl/|δq_F|_M, the sign by
  Feng et al.'s criterion sign(Δq_prevᵀ M δq_F) (Eqs. 88-89), positive on the first step.
  `predictor_tangent = "last"` (default) solves it with the tangent already factored at the
  last iterate of the increment just converged, one quadratic correction from the
  converged state, instead of factoring a new one there ("converged", the paper's): one
  factorisation less per increment (a third of them on §5.2), the same path to the
  tolerance under the cylindrical constraint (§5.2 16x16: the same 645 increments and 1495
  iterations, loads within 1.4e-8; bench/stepping.md; under displacement control, where
  increments fail and are cut back, the sequence of increments may change:
  bench/arclength.md).  A new tangent is factored after anything that leaves the kept one
  elsewhere: the first increment, a failed, rejected or refined one, an increment that
  converged on its predictor, or one whose corrections built no matrix of their own;
- first increment: `arc_length`, or `initial_load_factor` λ0 (Δl = λ0 |δq_F|_M);
- convergence: |R| <= tolerance · (|λ F_ext| + |reactions|), the forces in equilibrium;
- adaptive length Δl ← Δl √(N_desired/N) clipped to [1/2, 2] per increment;
- a failed increment (no convergence in max_iterations, non-finite residual) restores
  the converged state and halves Δl, from the second retry on alternating the tangent
  predictor with the secant one (along the last converged increment: near a
  bifurcation the tangent is nearly singular); plastic history is committed only on
  convergence.

Displacement control (`analysis.control = PROBE`, Batoz & Dhatt 1979): the quadratic
constraint is replaced by the linear one cᵀΔq = ±Δl, c the probe's selector (mean of one
displacement component over its nodes): δλ = (±Δl - cᵀ(Δq + δq_R)) / cᵀδq_F, no roots.
It follows the controlled displacement monotonically (the sign of the first increment)
through load maxima and minima, where the cylindrical constraint, on a path with a local
buckle, may turn back along the elastic unloading branch that plasticity makes available.

Retrace (issue 13): on a path with plastic flow, elastic unloading is an equilibrium path
too, and the cylindrical constraint at a local buckle may take it: the load falls, the
structure springs back, and the path wanders through negative loads.  A RetraceWatch on the
stop probe (the displacement the run is meant to drive) flags an increment that leaves that
probe more than `retrace_tolerance` of its furthest progress behind it while the load is
below the load at that furthest point and that dissipates almost nothing (plastic work per
arc length under UNLOADING_DISSIPATION of the recent increments': the dissipation argument
of Verhoosel, Remmers & Gutiérrez 2009, elastic unloading dissipates nothing, used here as
the test rather than as the constraint).  A genuine snap-back of the probe keeps
dissipating, and without plasticity nothing is flagged (a snap-through passes negative
loads, a snap-back turns the probe back: both are the path).  By
`analysis.retrace`: "switch" (default) rejects the increment and goes on by displacement
control of the stop probe (monotone by construction), and back to the cylindrical
constraint once the probe is past the turn (SWITCH_BACK_PAST; with the arc length it had),
or, with a quarter of it, if displacement control stalls (a snap-back of that
displacement); "stop"
ends the run (exit 3) naming the increment; "allow" is the plain method.  PathHealth
records the extremes, the largest retrace accepted, rejections and switches (run.json).

Accuracy (issue 13): plasticity is path dependent, and a long increment returns the whole
plastic flow of a local buckle in one backward-Euler step, off the path that finer
increments follow (on §5.2 up to 15 % in the load at the same deflection).  The largest
effective plastic strain increment of an increment is therefore bounded
(`analysis.max_plastic_increment`, by default 0.3 of the smallest yield strain): over
PLASTIC_OVERSHOOT times the bound the increment is retried shorter, and the next one is
sized to reach the bound at most.  The error then follows the bound, not the arc length.
Under displacement control the steps stay the user's (see run_arclength).
`analysis.max_dissipation_share` (by default 5e-3 on J2 paths) bounds, in the same way, the plastic work
of an increment as a share of the external work done up to its end (the loads' work
Σ ½(λ_n + λ) Fᵀ Δq, F the reference load): the dissipation of Verhoosel, Remmers & Gutiérrez
2009 used as a step size measure.  Early in the plastic range, where the history that later
buckles inherit is laid down, a share is large for a given plastic strain increment; later,
with much work done, it is small, so the bound refines where the strain bound lets increments
run long (§5.2 24x24: w = 20-140, where the default increments sit at the strain bound and
the load peak near w = 200 is decided; bench/paths_dissipation.md).

The driver knows nothing of elements: it needs a `problem` with residual(x, f, λ),
jacobian(x, J, λ), load_vector(x, v), commit(x), J, x (template) and a metric vector.
"""
import math
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Optional, Sequence, cast

from petsc4py import PETSc

from .factor_failure import OutOfMemory, memory_failure
from .factor_memory import factor_memory_refusal
from .problem import NO_PATH_MEASURES, ArcLengthProblem, Checkpoint, PathMeasures
from .records import LANDING_TOLERANCE, AnalysisFailure, Observer, StepRecord
from .reuse import ReusePolicy, Work
from .settings import ArcLengthSettings

# the stop probe watched for retracing: (its selector c, +1 or -1 (stop above or below), its name)
Monitor = tuple[PETSc.Vec, float, str]

__all__ = ["ArcLength", "ArcLengthFailure", "CAP_INCREMENTS", "CrisfieldArcLength", "DISSIPATION_SHARE_DEFAULT",
           "FIRST_INCREMENTS", "LANDING_TOLERANCE", "Landing", "MAX_REFINEMENTS", "Monitor", "StopTarget", "MAX_SWITCHES",
           "PLASTIC_INCREMENT_OF_YIELD", "PLASTIC_OVERSHOOT", "PathHealth", "RetraceWatch",
           "SWITCH_BACK_PAST", "UNLOADING_DISSIPATION", "constraint_correction", "run_arclength"]


class ArcLengthFailure(AnalysisFailure):
    """An arc-length increment that could not be converged, or a path stopped by its retrace watch."""


MAX_SWITCHES = 8       # between the cylindrical constraint and displacement control, per run
# after a retrace switched to displacement control, the cylindrical constraint takes over
# again (at its arc length before the switch) once the stop probe is this fraction of its
# furthest progress at the switch past that point: beyond the buckle whose unloading branch
# it took, where the bounds on the plastic increment act again (they do not under control).
# §5.2 16x16 (turn at w = 138.7): 1.76 % off the fine path when control finishes the run,
# 0.75 % with the return at 2 % (2.8 mm on)
SWITCH_BACK_PAST = 0.02
# an increment that turns the stop probe back while the load falls is elastic unloading when
# its plastic work per unit arc length is below this fraction of the largest of the last three
# accepted increments'.  Measured on §5.2 16x16: a genuine snap-back of the load point
# (w back 1.8 mm near 139 mm, the default scene) keeps dissipating 30-100 % of its
# neighbours' rate; the unloading branch that max_arc_length = 16 took dissipates 0-0.2 %
UNLOADING_DISSIPATION = 0.05
# accuracy bound (analysis.max_plastic_increment): an increment whose largest effective
# plastic strain increment exceeds the bound by this factor is retried shorter (scaled by
# bound / increment, at least by 1/4), at most MAX_REFINEMENTS times in a row; below it the
# next increment is sized to reach the bound at most
PLASTIC_OVERSHOOT = 1.5
PLASTIC_INCREMENT_OF_YIELD = 0.3     # the default bound: this fraction of the smallest yield strain
DISSIPATION_SHARE_DEFAULT = 5e-3    # the default share of the work done one increment may dissipate
MAX_REFINEMENTS = 4
# step_control = "auto" (Allgower & Georg 1990 §6.1: the step from the corrector's behaviour):
# the first increment reaches 1/FIRST_INCREMENTS of the linear response's way to the stop,
# no increment is longer than 1/CAP_INCREMENTS of that response's length (|Δq|_M at the stop,
# a measure of the model, not of its node count), an increment whose chord turns more than
# max_turn from its predictor is retried shorter, and the next is sized to half of max_turn.
# Measured on Sze §3.8 (8x8 .. 24x24, no step settings): tests/test_arclength_auto.py
FIRST_INCREMENTS = 20.0
CAP_INCREMENTS = 5.0


@dataclass(frozen=True)
class Landing:
    """The constraint of a landing increment: aᵀΔq = h, or Δλ = h where a is None."""
    a: Optional[PETSc.Vec]
    h: float


@dataclass(frozen=True)
class StopTarget:
    """The stop value of the path (analysis.stop) when it is linear in the unknowns: the load
    factor (a None) or a displacement/position probe, value = aᵀx + offset.  The increment
    that passes it is replaced by one that ends on it (Landing)."""
    target: float
    direction: float                 # +1: stop above the target, -1: below
    a: Optional[PETSc.Vec] = None
    offset: float = 0.0

    def value(self, x: PETSc.Vec, lam: float) -> float:
        return lam if self.a is None else cast(float, self.a.dot(x)) + self.offset

    def passed(self, x: PETSc.Vec, lam: float) -> bool:
        """Beyond the target by more than the landing tolerance."""
        return self.direction * (self.value(x, lam) - self.target) > LANDING_TOLERANCE * max(abs(self.target), 1.0)

    def landing(self, x_n: PETSc.Vec, lam_n: float) -> Landing:
        return Landing(self.a, self.target - self.value(x_n, lam_n))

    def linear_reach(self, x0: PETSc.Vec, dF: PETSc.Vec) -> Optional[float]:
        """|λ| at which the linear response dF (per unit load factor) from x0 reaches the
        target; None when it does not move the stop value."""
        rate = 1.0 if self.a is None else cast(float, self.a.dot(dF))
        gap = self.target - self.value(x0, 0.0)
        if rate == 0.0 or gap == 0.0 or not math.isfinite(gap / rate):
            return None
        return abs(gap / rate)


@dataclass
class PathHealth:
    """How the traced path went (run.json "path")."""
    monitored: Optional[str] = None              # the stop probe watched for retracing (None: the load only)
    min_load_factor: float = math.inf
    max_load_factor: float = -math.inf
    largest_retrace: float = 0.0       # of the monitored probe behind its furthest progress, accepted
    rejected_increments: int = 0       # turned back, not accepted
    cutbacks: int = 0                  # failed increments (halved arc length), all modes
    plastic_increment_bound: Optional[float] = None      # analysis.max_plastic_increment in force (None: off)
    refined_increments: int = 0        # converged but over max_plastic_increment: retried shorter
    largest_plastic_increment: float = 0.0     # of the accepted increments
    dissipation_share_bound: Optional[float] = None      # analysis.max_dissipation_share in force (None: off)
    largest_dissipation_share: float = 0.0     # plastic work / external work done, accepted increments
    switches: list[dict[str, Any]] = field(default_factory=list)   # {"increment", "to", "why"}
    allowed_retraces: int = 0          # increments the watch flags, kept because retrace = "allow"
    first_allowed_retrace: Optional[str] = None  # which, and why
    step_control: str = "plain"        # analysis.step_control in force
    first_arc_length: Optional[float] = None     # of the first accepted increment
    max_arc_length: Optional[float] = None       # the cap in force (auto: from the linear response)
    largest_turn: float = 0.0          # degrees, predictor to chord, of the accepted increments
    turn_refinements: int = 0          # increments retried shorter because the path turned too much
    coarse_increments: int = 0         # accepted though turning more than max_turn: the path is in doubt
    first_coarse: Optional[str] = None
    corners: int = 0                   # increments that start at a corner of the path (kept)
    first_corner: Optional[str] = None
    landed: Optional[bool] = None      # the last increment ended on the stop value (None: not reached)
    landing: Optional[str] = None      # how, or why not
    limit_points: list[dict[str, Any]] = field(default_factory=list)   # {"increment", "load_factor", ...}

    def doubt(self) -> Optional[str]:
        """Why the traced path is not to be trusted though every increment converged, or None:
        the auto step control could not resolve a turn of the path (step_control = "plain"
        takes the increments as given: it warns and records them, see note())."""
        if self.coarse_increments and self.step_control == "auto":
            return (f"{self.coarse_increments} increment(s) turned the path more than max_turn even after "
                    f"{MAX_REFINEMENTS} shorter tries (first: {self.first_coarse}): the path may have stepped "
                    f"over a turn there")
        return None

    def note(self) -> Optional[str]:
        """What a plain run's reason adds: its increments that turned more than max_turn."""
        if self.coarse_increments and self.step_control == "plain":
            return (f"{self.coarse_increments} increment(s) turned the path more than max_turn (first: "
                    f"{self.first_coarse}; step_control = 'plain' keeps the increments as given: see "
                    f"run.json path.coarse_increments)")
        return None

    def accepted(self, lam: float, back: float) -> None:
        self.min_load_factor = min(self.min_load_factor, lam)
        self.max_load_factor = max(self.max_load_factor, lam)
        self.largest_retrace = max(self.largest_retrace, back)

    def as_dict(self) -> dict[str, Any]:
        finite = math.isfinite(self.min_load_factor)
        return {"monitored": self.monitored, "min_load_factor": self.min_load_factor if finite else None,
                "max_load_factor": self.max_load_factor if finite else None,
                "largest_retrace": self.largest_retrace, "rejected_increments": self.rejected_increments,
                "cutbacks": self.cutbacks, "plastic_increment_bound": self.plastic_increment_bound,
                "refined_increments": self.refined_increments,
                "largest_plastic_increment": self.largest_plastic_increment,
                "dissipation_share_bound": self.dissipation_share_bound,
                "largest_dissipation_share": self.largest_dissipation_share, "switches": list(self.switches),
                "allowed_retraces": self.allowed_retraces, "first_allowed_retrace": self.first_allowed_retrace,
                "step_control": self.step_control, "first_arc_length": self.first_arc_length,
                "max_arc_length": self.max_arc_length if self.max_arc_length not in (None, math.inf) else None,
                "largest_turn_deg": self.largest_turn, "turn_refinements": self.turn_refinements,
                "coarse_increments": self.coarse_increments, "first_coarse": self.first_coarse,
                "corners": self.corners, "first_corner": self.first_corner,
                "landed": self.landed, "landing": self.landing, "limit_points": list(self.limit_points)}


class RetraceWatch:
    """Whether an increment turns the path back (module docstring).  selector: the stop
    probe's c (its value is cᵀx up to a constant), direction: +1 (stop above) or -1
    (below); None: nothing is watched (a stop on the load factor)."""

    def __init__(self, selector: Optional[PETSc.Vec], direction: float, tolerance: float):
        self.c, self.d, self.tol = selector, direction, tolerance
        self.origin, self.best, self.lam_best = 0.0, 0.0, 0.0     # (origin: cᵀx₀, set by start)
        self.rates: list[float] = []                # plastic work per unit arc length, last accepted increments
        self.last, self.last_step = 0.0, 0.0   # progress of the last accepted state, and its increment

    def start(self, x0: PETSc.Vec) -> None:
        if self.c is not None:
            self.origin = cast(float, self.c.dot(x0))

    def progress(self, x: PETSc.Vec) -> float:
        return self.d * (cast(float, self.c.dot(x)) - self.origin) if self.c is not None else 0.0

    def check(self, x: PETSc.Vec, lam: float, rate: float) -> tuple[float, Optional[str]]:
        """(how far the monitored probe is behind its furthest progress, why it counts as
        turning back or None); rate: the increment's plastic work per unit arc length."""
        prog = self.progress(x)
        back = max(self.best - prog, 0.0)
        recent = max(self.rates, default=0.0)
        if (self.c is not None and back > self.tol * self.best and lam < self.lam_best
                and rate < UNLOADING_DISSIPATION * recent):
            return back, (f"the stop probe went back {back:.4g} from its furthest progress {self.best:.4g} "
                          f"while the load factor fell from {self.lam_best:.6g} to {lam:.6g}, dissipating "
                          f"{rate / recent:.2%} of the recent increments' plastic work per arc length: "
                          f"elastic unloading")
        return back, None

    def accept(self, x: PETSc.Vec, lam: float, rate: float) -> None:
        prog = self.progress(x)
        if prog > self.best:
            self.best, self.lam_best = prog, lam
        self.rates = (self.rates + [rate])[-3:]
        self.last, self.last_step = prog, prog - self.last


class ArcLength:
    def __init__(self, problem: ArcLengthProblem, metric: PETSc.Vec, settings: ArcLengthSettings,
                 log: Callable[..., None] = print, control: Optional[PETSc.Vec] = None, work: Optional[Work] = None):
        self.p = problem
        self.M = metric
        self.c = control              # displacement control: the selector vector, else None
        self.direction: Optional[float] = None     # its sign, fixed by the first increment
        self.s = settings
        self.log = log
        self.ksp = PETSc.KSP().create(comm=problem.J.getComm())
        self.ksp.setOperators(problem.J)
        self.ksp.setFromOptions()
        self._memory_checked = False
        x = problem.x
        self.R, self.v, self.dR, self.dF = x.duplicate(), x.duplicate(), x.duplicate(), x.duplicate()
        self.Mw = x.duplicate()
        self.predictor = x.duplicate()      # the last increment's predicted Δq and Δλ
        self.predictor_dlam = 0.0
        # the length of a unit load factor in the turn's metric: |δq_F|_M at the reference
        # state (_auto_scale sets it; 0: the turn is measured in q alone)
        self.load_scale = 0.0
        self.reuse_factorization = settings.reuse_factorization
        # modified Newton (reuse.py): the predictor's tangent at the converged state is
        # always new (Feng's sign and the limit points need the current stiffness); the
        # corrections keep it while the residual contracts by max_contraction
        self.policy = ReusePolicy.for_settings(settings, across_steps=False)
        self.work = work if work is not None else Work()
        # the factored matrix is the tangent at an iterate of the last converged increment's
        # corrections (predictor_tangent = "last" may use it for the next predictor)
        self.tangent_at_last_iterate = False

    def forget_tangent(self) -> None:
        """The converged increment was not kept (rejected, refined): its tangent is not at
        the state the next increment starts from."""
        self.tangent_at_last_iterate = False

    # --------------------------------------------------------------- helpers
    def dot(self, a: PETSc.Vec, b: PETSc.Vec) -> float:
        self.Mw.pointwiseMult(self.M, a)
        return cast(float, self.Mw.dot(b))

    def _tangent_solves(self, x: PETSc.Vec, lam: float, need_residual_solve: bool, rebuild: bool = True) -> None:
        """Factor K(x) once (rebuild=False: keep the factored K of an earlier iterate);
        δq_F = K⁻¹ v and (optionally) δq_R = -K⁻¹ R."""
        if rebuild:
            self.p.jacobian(x, self.p.J, lam)
            self.ksp.setOperators(self.p.J)
            if not self._memory_checked:      # the first matrix: would its factorisation fit?
                self._memory_checked = True
                refusal = factor_memory_refusal(self.ksp)
                if refusal:
                    raise OutOfMemory(refusal)
            self.policy.built(None)
            self.work.jacobians += 1
            self.work.factorizations += 1
        else:
            self.policy.used()
        self.p.load_vector(x, self.v)
        self.ksp.solve(self.v, self.dF)
        self._check_ksp()
        if need_residual_solve:
            if not self.reuse_factorization:           # for the benchmark: factor again
                self.ksp.reset()
                self.ksp.setOperators(self.p.J)
                self.ksp.setFromOptions()
                self.work.factorizations += 1
            self.R.scale(-1.0)
            self.ksp.solve(self.R, self.dR)
            self.R.scale(-1.0)
            self._check_ksp()

    def _check_ksp(self) -> None:
        reason = cast(int, self.ksp.getConvergedReason())     # (an int; the stub names its class)
        if reason < 0:
            memory = memory_failure(self.ksp)
            if memory is not None:             # a shorter increment would factor the same matrix
                raise OutOfMemory(memory)
            raise ArcLengthFailure(f"linear solve failed ({reason})")

    # --------------------------------------------------------------- one increment
    def increment(self, x_n: PETSc.Vec, lam_n: float, dl: float, dq_prev: Optional[PETSc.Vec], first: bool,
                  secant: Optional[tuple[PETSc.Vec, float]] = None, landing: Optional["Landing"] = None
                  ) -> tuple[PETSc.Vec, float, PETSc.Vec, int, list[float], float]:
        """Returns (x, λ, Δq, iterations, residual history, Δl) or raises ArcLengthFailure;
        the predictor's Δq is kept in self.predictor (the turn of the path is measured
        against it).

        secant = (Δq_prev, Δλ_prev): predict along the last converged increment instead of
        the tangent (the retry near a bifurcation, where K is nearly singular and δq_F
        points anywhere).  landing = (a, h): the increment's constraint is the linear
        aᵀΔq = h (a None: Δλ = h) instead of the arc length: it ends on the stop value."""
        p, s = self.p, self.s
        self.policy.new_step()                  # no matrix of this increment yet
        x = x_n.copy()
        keep = s.predictor_tangent == "last" and self.tangent_at_last_iterate
        self.tangent_at_last_iterate = built = False
        if secant is not None:
            dq_s, dlam_s = secant
            if self.c is not None:
                assert self.direction is not None        # (fixed by the first increment)
                scale = self.direction * dl / cast(float, self.c.dot(dq_s))
            else:
                scale = dl / math.sqrt(self.dot(dq_s, dq_s))
            dq = dq_s.copy()
            dq.scale(scale)
            dlam = dlam_s * scale
        else:
            self._tangent_solves(x, lam_n, need_residual_solve=False, rebuild=not keep)
            nF = self.norm(self.dF)
            if not nF > 0.0 or not math.isfinite(nF):
                raise ArcLengthFailure("the tangent load response is zero or not finite")
            if landing is not None:
                dlam = landing.h / self._landing_response(landing)
            elif self.c is not None:
                dlam, dl = self._controlled_predictor(dl, first)
            else:
                dlam, dl = self._cylindrical_predictor(dl, nF, first, dq_prev)
            dq = self.dF.copy()
            dq.scale(dlam)
        self.predictor = dq.copy()
        self.predictor_dlam = dlam
        x.axpy(1.0, dq)
        lam = lam_n + dlam
        history: list[float] = []
        for it in range(1, s.max_iterations + 1):
            p.residual(x, self.R, lam)
            self.work.residuals += 1
            rnorm = cast(float, self.R.norm())
            history.append(rnorm)
            if not math.isfinite(rnorm):
                raise ArcLengthFailure("non-finite residual")
            # force scale: applied load plus support reactions at this iterate
            ref = p.force_scale(lam)
            if rnorm <= s.tolerance * max(ref, 1e-300):
                self.tangent_at_last_iterate = built
                return x, lam, dq, it - 1, history, dl
            rate = rnorm / history[-2] if len(history) > 1 and history[-2] > 0 else None
            rebuild = self.policy.rebuild(None, rate)
            built = built or rebuild
            self._tangent_solves(x, lam, need_residual_solve=True, rebuild=rebuild)
            self.work.iterations += 1
            if landing is not None:
                # aᵀ(Δq + δq_R + δλ δq_F) = h, or Δλ + δλ = h
                done = (lam - lam_n) if landing.a is None else (cast(float, landing.a.dot(dq))
                                                               + cast(float, landing.a.dot(self.dR)))
                eta, best = 1.0, (landing.h - done) / self._landing_response(landing)
            elif self.c is not None:
                # cᵀ(Δq + δq_R + δλ δq_F) = ±Δl
                assert self.direction is not None
                eta, best = 1.0, ((self.direction * dl - cast(float, self.c.dot(dq)) - cast(float, self.c.dot(self.dR)))
                                  / self._control_response())
            else:
                # constraint |dq + η dR + δλ dF|_M = dl
                FF = self.dot(self.dF, self.dF)
                FQ = self.dot(self.dF, dq)
                FR = self.dot(self.dF, self.dR)
                QQ = self.dot(dq, dq)
                QR = self.dot(dq, self.dR)
                RR = self.dot(self.dR, self.dR)
                eta, best = constraint_correction(FF, FQ, FR, QQ, QR, RR, dl)
            dq.axpy(eta, self.dR)
            dq.axpy(best, self.dF)
            x.axpy(eta, self.dR)
            x.axpy(best, self.dF)
            lam += best
        raise ArcLengthFailure(f"no convergence in {s.max_iterations} iterations "
                               f"(residual {history[-1]:.3e}, target {s.tolerance * ref:.3e})")

    def _cylindrical_predictor(self, dl: float, nF: float, first: bool,
                               dq_prev: Optional[PETSc.Vec]) -> tuple[float, float]:
        """(δλ, Δl) of the tangent predictor on |Δq|_M = Δl, nF = |δq_F|_M: the first
        increment from arc_length or initial_load_factor, later ones signed by Feng et al."""
        if first and self.s.initial_load_factor:
            dl = abs(self.s.initial_load_factor) * nF
            sign = math.copysign(1.0, self.s.initial_load_factor)
        else:
            sign = 1.0 if dq_prev is None or self.dot(dq_prev, self.dF) >= 0.0 else -1.0
        return sign * dl / nF, dl

    def load_response(self, x: PETSc.Vec, lam: float) -> PETSc.Vec:
        """δq_F = K(x)⁻¹ ∂F/∂λ, K factored anew (kept for the next predictor where allowed)."""
        self._tangent_solves(x, lam, need_residual_solve=False)
        return self.dF

    def _landing_response(self, landing: "Landing") -> float:
        """aᵀδq_F (1 for a constraint on Δλ)."""
        if landing.a is None:
            return 1.0
        aF = cast(float, landing.a.dot(self.dF))
        if aF == 0.0 or not math.isfinite(aF):
            raise ArcLengthFailure("the stop probe does not respond to the load here")
        return aF

    def norm(self, a: PETSc.Vec) -> float:
        return math.sqrt(max(self.dot(a, a), 0.0))

    def turn(self, dq: PETSc.Vec, dlam: float) -> float:
        """The angle (degrees) between the last increment's predictor and its converged
        chord (Δq, Δλ): how far the path bent within the increment, in the space of q and
        λ (λ scaled by load_scale, so that a load maximum is a turn of the path as much as
        a change of the deformation's shape is)."""
        w = self.load_scale ** 2
        pp = self.dot(self.predictor, self.predictor) + w * self.predictor_dlam ** 2
        cc = self.dot(dq, dq) + w * dlam ** 2
        if not (pp > 0.0 and cc > 0.0):
            return 0.0
        cos = (self.dot(self.predictor, dq) + w * self.predictor_dlam * dlam) / math.sqrt(pp * cc)
        return math.degrees(math.acos(min(max(cos, -1.0), 1.0)))

    def _control_response(self) -> float:
        """cᵀδq_F: how the controlled displacement responds to the load."""
        assert self.c is not None
        cF = cast(float, self.c.dot(self.dF))
        if cF == 0.0 or not math.isfinite(cF):
            raise ArcLengthFailure("the controlled displacement does not respond to the load (a limit "
                                   "point of the control: try the cylindrical constraint)")
        return cF

    def _controlled_predictor(self, dl: float, first: bool) -> tuple[float, float]:
        """Displacement control: (δλ, Δl) of the tangent predictor; the first increment
        fixes the direction (load growing, or the sign of initial_load_factor)."""
        cF = self._control_response()
        if first:
            lam0 = self.s.initial_load_factor
            dlam = lam0 if lam0 else dl / abs(cF)
            self.direction = math.copysign(1.0, dlam * cF)
            return dlam, abs(dlam * cF)
        assert self.direction is not None
        return self.direction * dl / cF, dl


def constraint_correction(FF: float, FQ: float, FR: float, QQ: float, QR: float, RR: float,
                          dl: float) -> tuple[float, float]:
    """(η, δλ) with |Δq + η δq_R + δλ δq_F|_M = Δl, from the M-products of δq_F (F),
    the current increment Δq (Q) and δq_R (R).  η = 1 unless the roots are complex
    (Lam & Morley); of the two roots the one closest in angle to Δq."""
    def coeffs(eta: float) -> tuple[float, float, float]:
        return FF, 2.0 * (FQ + eta * FR), QQ + 2.0 * eta * QR + eta * eta * RR - dl * dl

    eta = 1.0
    a, b, c = coeffs(eta)
    disc = b * b - 4.0 * a * c
    if disc < 0.0:
        # disc(η) = Aη² + Bη + C; largest η in (0, 1] with disc >= 0
        A = 4.0 * FR * FR - 4.0 * a * RR
        B = 8.0 * FQ * FR - 8.0 * a * QR
        C = 4.0 * FQ * FQ - 4.0 * a * (QQ - dl * dl)
        eta = _largest_root_in_unit(A, B, C)
        a, b, c = coeffs(eta)
        disc = max(b * b - 4.0 * a * c, 0.0)
    sq = math.sqrt(disc)
    roots = ((-b + sq) / (2.0 * a), (-b - sq) / (2.0 * a))
    # angle criterion: Δq_newᵀ M Δq = QQ + η QR + δλ FQ largest
    best = max(roots, key=lambda r: QQ + eta * QR + r * FQ)
    return eta, best


def _largest_root_in_unit(A: float, B: float, C: float) -> float:
    """Largest η in (0, 1] with Aη² + Bη + C >= 0, given C >= 0 (η → 0 always works)."""
    if A * 1 + B + C >= 0.0:
        return 1.0
    if A == 0.0:
        return min(1.0, max(-C / B, 1e-12)) if B != 0 else 1.0
    disc = B * B - 4.0 * A * C
    if disc < 0.0:
        return 1e-12
    r = sorted(((-B - math.sqrt(disc)) / (2 * A), (-B + math.sqrt(disc)) / (2 * A)))
    inside = [t for t in r if 0.0 < t <= 1.0]
    return 0.999 * max(inside) if inside else 1e-12


def run_arclength(analysis: ArcLengthSettings, problem: ArcLengthProblem, observer: Observer,
                  log: Callable[..., None] = print, control: Optional[PETSc.Vec] = None, targets: Sequence[float] = (),
                  work: Optional[Work] = None, monitor: Optional[Monitor] = None, health: Optional["PathHealth"] = None,
                  measures: PathMeasures = NO_PATH_MEASURES, stop: Optional[StopTarget] = None,
                  singular: Optional[Callable[[PETSc.Vec, float], Optional[str]]] = None) -> tuple[int, int, bool]:
    """Trace the path. observer(StepRecord) is called after each converged increment and
    returns True to stop (the stop criterion); otherwise the run ends after max_steps.
    control: the selector vector c of a controlled displacement (else the cylindrical
    constraint); targets: values of cᵀx that increments land on exactly (shortened, the
    step size itself kept), e.g. the stages of a figure; monitor: (selector, direction,
    name) of the stop probe, watched for retracing (analysis.retrace); health: a
    PathHealth to fill; measures: the plastic work and strain of an increment (the accuracy
    bounds; NO_PATH_MEASURES for a problem without plasticity); stop: the stop value when it
    is linear in the unknowns (landed on exactly; the auto step control's scale); singular(x,
    λ): why the tangent at the start is singular, or None (asked when the first increment
    fails, before any cut-back: solvers/static.run_static).  Returns
    (increments, iterations, stopped); work: a reuse.Work that counts what the run spends."""
    targets = list(targets)
    s = analysis
    health = health if health is not None else PathHealth()
    M = problem.arclength_metric()
    solver = ArcLength(problem, M, s, log=log, control=control, work=work)
    x_n = problem.x
    problem.start.copy(x_n)
    observer(StepRecord(0, 0.0, 0.0, 0, x_n, solver=solver))    # the start: history.csv's row 0
    selector, direction = (monitor[0], monitor[1]) if monitor else (None, 1.0)
    watch = RetraceWatch(selector, direction, s.retrace_tolerance)
    health.monitored = monitor[2] if monitor else None
    watch.start(x_n)
    lam_n, dlam_prev, arc = 0.0, 0.0, 0.0
    dq_prev: Optional[PETSc.Vec] = None
    dl = s.arc_length or 0.0
    dl_max = s.max_arc_length or math.inf
    auto = s.step_control == "auto"
    health.step_control = s.step_control
    if auto:
        s, dl, dl_auto = _auto_scale(solver, s, x_n, stop, log)
        # the cap is a length of the cylindrical norm: under displacement control the step is
        # the controlled displacement's, which max_arc_length alone caps
        dl_max = dl_auto if control is None else (s.max_arc_length or math.inf)
        solver.s = s
    health.max_arc_length = dl_max
    nominal_turn = 0.5 * s.max_turn
    turn_tried: Optional[tuple[float, float]] = None    # (arc length, turn) of the try refined for its turn
    step, cutbacks, total_its, dl_first, refinements = 0, 0, 0, 0.0, 0
    bound = s.max_plastic_increment or 0.0
    share_bound = s.max_dissipation_share or 0.0
    health.plastic_increment_bound = bound or None
    health.dissipation_share_bound = share_bound or None
    external_work = 0.0                  # of the loads, up to the last accepted increment
    dl_cylindrical = 0.0
    turned_at = 0.0                      # the probe's furthest progress when the path turned back

    def switched() -> bool:
        """Going on by displacement control of the stop probe after a retrace."""
        return monitor is not None and solver.c is monitor[0]

    def switch(to_control: bool, why: str, stalled: bool = True) -> None:
        nonlocal dl, dl_first, dl_cylindrical, cutbacks, turned_at
        if len(health.switches) >= MAX_SWITCHES:
            raise ArcLengthFailure(f"increment {step + 1} (load factor {lam_n:.6g}): {why}; {MAX_SWITCHES} "
                                   f"switches between the cylindrical constraint and displacement control "
                                   f"did not get past it") from None
        health.switches.append({"increment": step + 1, "to": "displacement control" if to_control else "cylindrical",
                                "why": why})
        if to_control:
            assert monitor is not None               # (a switch needs the watched probe)
            dl_cylindrical, turned_at = dl, watch.best
            solver.c, solver.direction = monitor[0], monitor[1]
            dl = max(abs(watch.last_step), s.retrace_tolerance * watch.best, 1e-12)
        else:
            # displacement control of the probe stalled: the path snaps back in it here, and
            # the cylindrical constraint must follow that with an arc length short enough not
            # to reach the unloading branch again (a quarter at each return); past the turn
            # (SWITCH_BACK_PAST) it resumes with its own arc length
            solver.c, solver.direction = None, None
            if stalled:
                dl_cylindrical /= 4.0
            dl = dl_cylindrical
        dl_first, cutbacks = 0.0, 0
        log(f"increment {step + 1}: {why}; going on by "
            + (f"displacement control of {monitor[2] if monitor else ''} (step {dl:.4g})" if to_control
               else f"the cylindrical constraint (arc length {dl:.4g})"))

    while step < s.max_steps:
        try:
            # after two failed tries with the tangent predictor, alternate with the secant one
            secant = (dq_prev, dlam_prev) if dq_prev is not None and cutbacks >= 2 and cutbacks % 2 == 0 else None
            dl_try = _landing_length(control, solver.direction, x_n, targets, dl) if step else dl
            built = solver.work.factorizations
            x, lam, dq, its, _, dl_used = solver.increment(x_n, lam_n, dl_try, dq_prev, first=(step == 0),
                                                              secant=secant)
            turn = solver.turn(dq, lam - lam_n)
        except ArcLengthFailure as err:
            if step == 0 and cutbacks == 0 and singular is not None:
                why = singular(x_n, lam_n)
                if why is not None:
                    raise ArcLengthFailure(f"increment 1 (load factor {lam_n:.6g}) failed ({err}): {why}") from None
            cutbacks += 1
            health.cutbacks += 1
            stalled = dl_first and dl < 1e-6 * dl_first
            if switched() and (cutbacks > s.max_cutbacks or stalled):
                # displacement control of the stop probe cannot pass here (a limit point of it)
                switch(False, f"displacement control stalled ({err})")
                continue
            if cutbacks > s.max_cutbacks:
                raise ArcLengthFailure(f"increment {step + 1} (load factor {lam_n:.6g}) failed after "
                                       f"{cutbacks - 1} cut-backs: {err}") from None
            if stalled:
                # cut-backs between tiny converged increments: the path does not go on from here
                # (a bifurcation, or under displacement control a snap-back of the controlled value)
                raise ArcLengthFailure(f"increment {step + 1} (load factor {lam_n:.6g}): the arc length fell to "
                                       f"{dl:.3g}, 1e-6 of the first increment's: the path stalls here "
                                       f"({err})") from None
            dl = (dl or 0.0) / 2.0
            if step == 0 and s.initial_load_factor:
                s = replace(s, initial_load_factor=s.initial_load_factor / 2.0)
                solver.s = s             # the solver sizes the first predictor from its settings
                log(f"increment 1: {err}; halving the first load factor to {s.initial_load_factor:.4g}")
            else:
                log(f"increment {step + 1}: {err}; halving the arc length to {dl:.4g}")
            continue
        # plastic work of the increment per unit arc length (0 without plasticity)
        rate = measures.dissipation(x) / max(dl_used, 1e-300)
        back, why = watch.check(x, lam, rate)
        # only the cylindrical constraint can take the unloading branch: displacement control
        # moves its probe forward by construction (it may start behind the furthest point,
        # after an accepted snap-back, and must not count as turning back)
        if why is not None and solver.c is None:
            if s.retrace == "allow":
                # the paper's plain method: kept, but never silently
                health.allowed_retraces += 1
                if health.first_allowed_retrace is None:
                    health.first_allowed_retrace = f"increment {step + 1}: {why}"
                    log(f"warning: increment {step + 1}: the path turns back ({why}); kept, as analysis.retrace = "
                        f"'allow' asks: the path from here may be the unloading branch "
                        f"(run.json path.allowed_retraces)")
            else:
                solver.forget_tangent()
                health.rejected_increments += 1
                if s.retrace == "switch" and monitor is not None:
                    switch(True, f"the path turns back ({why}); increment rejected")
                    continue
                raise ArcLengthFailure(f"increment {step + 1} (load factor {lam_n:.6g} -> {lam:.6g}): the path "
                                       f"turns back: {why}; nothing of it was kept (analysis.retrace = {s.retrace!r})")
        # the bounds refine the cylindrical constraint only: under displacement control a
        # shorter step can end on a snap-back of the controlled displacement (a limit point
        # of it, where the control stalls) that a longer one steps over (§5.2 8x8, w = 185)
        cylindrical = solver.c is None
        bounded = bound and cylindrical
        dep = measures.plastic_strain_increment(x) if bounded else 0.0
        # the work done up to the end of the increment, and the share of it the increment dissipates
        work_done = external_work + _loads_work(solver, lam_n, lam, dq)
        share = rate * dl_used / work_done if cylindrical and work_done > 0.0 else 0.0
        # the accuracy bounds (a bound of 0 is off) and the measures of this increment: path-
        # dependent plasticity, a long increment returns the whole plastic flow of a local
        # buckle in one step, off the path a finer one follows (bench/paths.md)
        limits = ((bound, dep, "plastic strain increment {m:.3g} over the bound {b:.3g}"),
                  (share_bound, share, "it dissipates {m:.3g} of the work done, over the bound {b:.3g}"))
        # (scale, why, whether the path's turn is what exceeds)
        overshoots = [(b / m, what.format(m=m, b=b), False) for b, m, what in limits
                      if b and m > PLASTIC_OVERSHOOT * b and step > 0]
        # the turn of the path within the increment (auto step control; cylindrical only:
        # displacement control's steps are the control's)
        too_coarse = cylindrical and turn > s.max_turn
        # a corner of the path (plastic flow setting in or stopping, the tangent changes at
        # once): the turn does not fall with the step.  Shortened to a quarter or less, an
        # increment on a smooth path turns that much less (κ Δl / 2); one that still turns
        # three quarters as much starts at a corner, and is kept
        corner = (too_coarse and auto and turn_tried is not None and dl_used <= 0.6 * turn_tried[0]
                  and turn > 0.75 * turn_tried[1])
        if corner:
            too_coarse = False
            health.corners += 1
            if health.first_corner is None:
                health.first_corner = f"increment {step + 1}, load factor {lam_n:.6g}, {turn:.3g} degrees"
        if too_coarse and auto:
            overshoots.append((nominal_turn / turn, f"the path turned {turn:.3g} degrees within it, over "
                                                    f"max_turn = {s.max_turn:g}", True))
        if overshoots and refinements < MAX_REFINEMENTS:
            scale, why, turned = min(overshoots)    # the bound exceeded most
            refinements += 1
            solver.forget_tangent()
            if turned:
                health.turn_refinements += 1
                turn_tried = (dl_used, turn)
            else:
                health.refined_increments += 1
            scale = max(scale, 0.25)
            dl = dl_used * scale
            if step == 0 and s.initial_load_factor:
                s = replace(s, initial_load_factor=s.initial_load_factor * scale)
                solver.s = s
            log(f"increment {step + 1}: {why}; retrying with arc length {dl:.4g}")
            continue
        refinements, turn_tried = 0, None
        if too_coarse:
            # kept: step_control = "plain", or auto after MAX_REFINEMENTS retries (a kink)
            health.coarse_increments += 1
            if health.first_coarse is None:
                health.first_coarse = f"increment {step + 1}, load factor {lam_n:.6g} -> {lam:.6g}, {turn:.3g} degrees"
                log(f"warning: increment {step + 1}: the path turned {turn:.3g} degrees within it, over max_turn = "
                    f"{s.max_turn:g}: it may have stepped over a turn of the path (run.json path.coarse_increments"
                    + ("; step_control = 'auto' shortens such increments)" if not auto else ")"))
        if stop is not None and stop.passed(x, lam):
            # past the stop value: the increment is done again from the converged state,
            # constrained to end on it (a load factor or a probe's linear value)
            solver.forget_tangent()           # (the kept one is at the passing try's last iterate)
            try:
                x, lam, dq, its_landing, _, _ = solver.increment(x_n, lam_n, dl_used, dq_prev, first=False,
                                                                 landing=stop.landing(x_n, lam_n))
                its, dl_used = its_landing, solver.norm(dq)
                health.landed, health.landing = True, f"increment {step + 1} shortened to end on the stop value"
                work_done = external_work + _loads_work(solver, lam_n, lam, dq)
            except ArcLengthFailure as err:
                solver.forget_tangent()
                health.landed = False
                health.landing = (f"increment {step + 1} passed the stop value ({stop.value(x, lam):.6g} against "
                                  f"{stop.target:.6g}) and the landing on it did not converge: {err}")
                log(f"warning: {health.landing}; kept")
        external_work = work_done
        health.largest_plastic_increment = max(health.largest_plastic_increment, dep)
        health.largest_turn = max(health.largest_turn, turn if cylindrical else 0.0)
        health.first_arc_length = health.first_arc_length or dl_used
        health.largest_dissipation_share = max(health.largest_dissipation_share, share)
        dl = dl_used if dl_try == dl else dl          # a landing shortens this increment only
        dl_first = dl_first or dl_used
        problem.commit(x)
        x.copy(x_n)
        step += 1
        total_its += its
        arc += dl
        dq_prev = dq
        dlam_prev = lam - lam_n
        lam_n = lam
        cutbacks = 0
        watch.accept(x_n, lam_n, rate)
        health.accepted(lam_n, back)
        if observer(StepRecord(step, arc, lam, its, x_n)):
            return step, total_its, True
        # past the buckle that turned the path back, while switches are left for another
        # retrace: the cylindrical constraint again (its bounds keep the plastic path accurate)
        if (switched() and watch.last > (1.0 + SWITCH_BACK_PAST) * turned_at
                and len(health.switches) + 2 < MAX_SWITCHES):
            switch(False, f"the stop probe is {watch.last - turned_at:.4g} past its progress "
                          f"{turned_at:.4g} where the path turned back", stalled=False)
            continue
        # modified Newton: the increment's cost is its factorisations, not its corrections
        effort = its if not solver.policy.modified else solver.work.factorizations - built
        factor = math.sqrt(s.desired_iterations / max(effort, 1))
        dl = min(dl * min(max(factor, 0.5), 2.0), dl_max)
        # and no longer than reaches a bound at the rate of this one
        for limit, measure, _ in limits:
            if limit and measure > 0.0:
                dl = min(dl, dl_used * limit / measure)
        if auto and cylindrical and turn > 0.0:
            # the turn grows with the increment's length (κ Δl / 2 on a path of curvature κ)
            dl = min(dl, dl_used * nominal_turn / turn)
    return step, total_its, False


def _loads_work(solver: ArcLength, lam_n: float, lam: float, dq: PETSc.Vec) -> float:
    """The loads' work over an increment: trapezoid in λ, F at its last iterate (exact for
    dead loads)."""
    return 0.5 * (lam_n + lam) * cast(float, solver.v.dot(dq))


def _auto_scale(solver: ArcLength, s: ArcLengthSettings, x0: PETSc.Vec, stop: Optional[StopTarget],
                log: Callable[..., None]) -> tuple[ArcLengthSettings, float, float]:
    """step_control = "auto": (settings with the first increment, first arc length, cap)
    from the linear response δq_F at the reference state: the load factor λ_lin at which
    it reaches the stop value (1 when the stop is not linear in the unknowns), and its
    length λ_lin |δq_F|_M.  The tangent factored here is the first predictor's."""
    dF = solver.load_response(x0, 0.0)
    solver.tangent_at_last_iterate = s.predictor_tangent == "last"    # (at x0: the first predictor's)
    nF = solver.norm(dF)
    solver.load_scale = nF
    reach = (stop.linear_reach(x0, dF) if stop is not None else None) or 1.0
    length = reach * nF
    if not (length > 0.0 and math.isfinite(length)):
        raise ArcLengthFailure("the tangent load response at the reference state is zero or not finite: "
                               "no load, or a mechanism (a rigid motion left free)")
    dl_max = s.max_arc_length or length / CAP_INCREMENTS
    dl = s.arc_length or 0.0
    if s.arc_length is None and s.initial_load_factor is None:
        s = replace(s, initial_load_factor=reach / FIRST_INCREMENTS)
    elif s.initial_load_factor is not None and abs(s.initial_load_factor) * nF > dl_max:
        s = replace(s, initial_load_factor=math.copysign(dl_max / nF, s.initial_load_factor))
        log(f"the first load factor is capped to {s.initial_load_factor:.4g} (an arc length of {dl_max:.4g})")
    elif dl > dl_max:
        log(f"the first arc length is capped to {dl_max:.4g}")
        dl = dl_max
    return s, dl, dl_max


def _landing_length(control: Optional[PETSc.Vec], direction: Optional[float], x_n: PETSc.Vec,
                    targets: list[float], dl: float) -> float:
    """The step that lands the controlled displacement on the next target it has not
    passed (targets are dropped as they are reached), or dl."""
    if control is None or direction is None or not targets:
        return dl
    cx = cast(float, control.dot(x_n))
    while targets and direction * (targets[0] - cx) <= 1e-9 * max(abs(targets[0]), 1.0):
        targets.pop(0)
    if targets and direction * (targets[0] - cx) < dl:
        return direction * (targets[0] - cx)
    return dl


class CrisfieldArcLength:
    """Our arc length (run_arclength) as a problem.Solver; the keywords are run_arclength's."""

    def __init__(self, problem: ArcLengthProblem, settings: ArcLengthSettings, log: Callable[..., None] = print,
                 work: Optional[Work] = None, control: Optional[PETSc.Vec] = None, targets: Sequence[float] = (),
                 monitor: Optional[Monitor] = None, health: Optional[PathHealth] = None,
                 measures: PathMeasures = NO_PATH_MEASURES, stop: Optional[StopTarget] = None,
                 singular: Optional[Callable[[PETSc.Vec, float], Optional[str]]] = None):
        self.problem, self.settings, self.log, self.work = problem, settings, log, work
        self.singular = singular
        self.control, self.targets, self.monitor, self.health, self.measures = control, targets, monitor, health, measures
        self.stop = stop

    def run(self, observer: Observer, resume: Optional[Checkpoint] = None) -> tuple[int, int, bool]:
        if resume is not None:
            raise ValueError("an arc-length analysis is not continued from a checkpoint")
        return run_arclength(self.settings, self.problem, observer, log=self.log, control=self.control,
                             targets=self.targets, work=self.work, monitor=self.monitor, health=self.health,
                             measures=self.measures, stop=self.stop, singular=self.singular)
