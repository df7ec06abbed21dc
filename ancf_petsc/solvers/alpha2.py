"""PETSc's generalized-α for second-order systems (TSALPHA2) as an alternative integrator,
constraints included.

The TS unknown is U = [q; μ] (the saddle-point layout of saddle.py: the multipliers last,
on the last rank), and the residual handed to TS is

    F_q = M q̈ + F_int(q) - Σ_k φ_k(t) F_k + κ Φ_q(q)ᵀ μ,    F_μ = κ Φ(q)

(held coordinates as rows s (q - q̄)), with the multipliers scaled as λ = κ μ,
κ = s + β'·mean diag(M) (β' = (1-α_m)/(h²β(1-α_f)), our α's from ρ∞): the size of the
structural diagonal of the iteration matrix, so that the constraint rows and columns sit
on its scale for any h (the role of the scaling in saddle.py).  The Jacobian TS asks for is

    [K_t + a M + κ Σ μ ∂²Φ,  κ Φ_qᵀ;  κ Φ_q,  0]       (a: TS's shift for U_tt),

assembled on the same COO pattern as our own integrator's matrix and factored by the
KSP/PC in force (MUMPS LU by default; every -ts_/-snes_/-ksp_/-pc_ option applies; the
radius is the scene's rho_inf, -ts_alpha_radius overrides).

What differs from `generalized-alpha` is the method itself: TSALPHA2 is the
Chung-Hulbert form, which evaluates the whole residual at the α-weighted intermediate
state (refs/generalized_alpha.md §3).  The constraints are therefore enforced at
q_{n+α_f}, not at q_{n+1} as in Arnold & Brüls: linear joints (to the ground, clamps)
still hold at every step end (Φ(q_{n+α_f}) = 0 and Φ(q_n) = 0 give Φ(q_{n+1}) = 0), but
the rigid bodies' quadratic normality constraints drift at q_{n+1}
(`constraint_residual` shows it; docs/theory/dynamics.md).  μ is integrated as a second-order
unknown like q (its rates mean nothing and enter nothing), and TS's own start-up (two
backward-Euler half steps) provides the initial acceleration and multipliers.
Plastic history is committed at q_{n+1} after each converged step (post-step hook); a
failed Newton solve halves the step up to max_cutbacks times, and it grows back by
doubling towards dt.
"""
from dataclasses import dataclass
from typing import Callable, Optional, cast

import numpy as np
from petsc4py import PETSc

from .dynamic import DynamicFailure, DynamicProblem, alpha_parameters, landing_times
from .limits import ALPHA2_RIGID_MAX_RHO
from .options import OptionsScope, SolverOptionError
from .problem import Checkpoint, DynamicAssembly
from .records import Observer, StepRecord, reason_name_of
from .reuse import Work
from .saddle import SaddlePointSystem
from .sequential_lu import tell_fallback
from .settings import DynamicSettings

__all__ = ["Alpha2"]


@dataclass
class _Progress:
    steps: int = 0
    iterations: int = 0
    stopped: bool = False
    error: Optional[BaseException] = None     # raised by the observer inside TSSolve: re-raised after it


class Alpha2:
    def __init__(self, problem: DynamicProblem, settings: DynamicSettings, options: Optional[OptionsScope] = None,
                 work: Optional[Work] = None, log: Optional[Callable[..., None]] = None,
                 output_interval: Optional[float] = None):
        """problem: the DynamicProblem of the run (the state TS advances: q, q̇, λ; built once
        by the analysis, analyses.py); options: the OptionsScope of the run, which holds our defaults until it closes;
        work: a reuse.Work that counts what the run spends (SNES decides the Jacobians:
        -snes_lag_jacobian); log: where a change of linear solver is told; output_interval:
        adaptive steps (analysis.adaptive), the field output times' spacing, landed on."""
        self.work = work if work is not None else Work()
        self.log = log if log is not None else (lambda *a: None)
        self.p = problem
        self.s = settings
        asm: DynamicAssembly = problem.asm
        self.system = SaddlePointSystem(asm, self.p.joints, whole_matrix=True)
        self.nloc = asm.x.getLocalSize()
        self._last = asm.comm.getRank() == asm.comm.getSize() - 1
        am, af, _, beta = alpha_parameters(settings.rho_inf)
        h = settings.dt
        self.kappa = asm.con_scale + (1.0 - am) / (h * h * beta * (1.0 - af)) * self.p.mass_diag
        self._q, self._f = asm.x.duplicate(), asm.x.duplicate()
        # the scene's values as defaults, under the command line
        (options if options is not None else OptionsScope()).insert(self.defaults(settings))
        radius = PETSc.Options().getReal("ts_alpha_radius")
        if asm.model.rigid_bodies and radius > ALPHA2_RIGID_MAX_RHO:
            # the scene check refuses rho_inf > 0.95 here; -ts_alpha_radius must not slip past it
            raise SolverOptionError(f"-ts_alpha_radius {radius:g}: TSALPHA2 with rigid bodies needs a radius <= "
                                 f"{ALPHA2_RIGID_MAX_RHO} (their constraints are enforced at the "
                                 "alpha-intermediate state, unstable without numerical damping: solvers/limits.py)")
        ts = self.ts = PETSc.TS().create(comm=asm.comm)
        ts.setType(PETSc.TS.Type.ALPHA2)
        ts.setI2Function(self._function, self.system.rhs.duplicate())
        ts.setI2Jacobian(self._jacobian, self.system.A, self.system.A)
        ts.setTimeStep(h)
        ts.setMaxTime(settings.t_end)
        ts.setMaxSteps(10 ** 9)
        ts.setExactFinalTime(PETSc.TS.ExactFinalTime.MATCHSTEP)  # type: ignore[arg-type]  # (the stub's enum)
        # a failed Newton solve halves the step (TSAdapt's scale_solve_failed), up to
        # max_cutbacks times in a row; the step grows back by doubling (run's post-step
        # hook) as in our integrator; -ts_max_snes_failures / -ts_max_reject override
        ts.setMaxSNESFailures(getattr(PETSc, "UNLIMITED", -1))
        ts.setMaxStepRejections(settings.max_cutbacks)
        ts.setErrorIfStepFails(False)        # a failed step ends TSSolve with a reason, reported below
        self._stops: list[float] = []
        if settings.adaptive:
            # TSAdapt's error test on the coordinates as ours (solvers/step_control.py): absolute
            # tolerance tolerance·ℓ (ℓ the model's size), no relative part, the multipliers not tested
            atol = self.system.rhs.duplicate()
            aa = atol.getArray()
            aa[:] = 1e300
            aa[:self.nloc] = settings.adaptive["tolerance"] * problem.error_length
            del aa
            ts.setTolerances(rtol=0.0, atol=atol)  # type: ignore[arg-type]  # (the stub: float only; PETSc takes a Vec)
            self._stops, _ = landing_times(problem, settings.t_end, output_interval)
        ts.setFromOptions()
        # (TSALPHA2's step adaptor is 'none' unless -ts_adapt_type says otherwise)
        self._grow_back = PETSc.Options().getString("ts_adapt_type", "none") == "none"

    @staticmethod
    def defaults(settings: DynamicSettings) -> dict[str, object]:
        out: dict[str, object] = {"ts_alpha_radius": settings.rho_inf, "snes_rtol": settings.tolerance,
                                  "snes_max_it": settings.max_iterations}
        if settings.adaptive:
            # PETSc's step adaptor on TSALPHA2's own error estimate, in the max norm as ours
            out.update({"ts_adapt_type": "basic", "ts_adapt_wnormtype": "infinity",
                        "ts_adapt_dt_min": settings.adaptive.get("dt_min", 1e-8 * settings.t_end),
                        "ts_adapt_dt_max": settings.adaptive.get("dt_max", settings.t_end)})
        return out

    def adaptive_summary(self) -> dict[str, object]:
        """run.json dynamic.adaptive of a TSALPHA2 run with TSAdapt."""
        return {"adaptor": PETSc.Options().getString("ts_adapt_type", "none"),
                "steps_rejected": self.ts.getStepRejections()}

    # -- the augmented vector [q; μ] and its parts -------------------------------------
    def _split(self, U: PETSc.Vec) -> tuple[np.ndarray, np.ndarray]:
        """(q owned array, λ on every rank) of an augmented vector."""
        ua = U.getArray(readonly=True)
        q = ua[:self.nloc]
        if not self.p.joints.count:
            return q, self.p.lam
        mu = ua[self.nloc:].copy() if self._last else None
        comm = self.p.asm.comm
        if comm.getSize() > 1:
            mu = comm.tompi4py().bcast(mu, root=comm.getSize() - 1)
        assert mu is not None             # (the last rank's, on every rank)
        return q, self.kappa * mu

    def _function(self, ts: PETSc.TS, t: float, U: PETSc.Vec, V: PETSc.Vec, A: PETSc.Vec, F: PETSc.Vec) -> None:
        self.work.residuals += 1
        q, lam = self._split(U)
        self._q.setArray(q)  # type: ignore[arg-type]  # (an array)
        self.p.tmp.setArray(A.getArray(readonly=True)[:self.nloc])  # type: ignore[arg-type]
        self.p.equations_of_motion(self._q, self.p.tmp, lam, t, self._f)
        fa = F.getArray()
        fa[:self.nloc] = self._f.getArray(readonly=True)
        if self.p.joints.count:
            phi = self.p.joints.residual(q)
            if self._last:
                fa[self.nloc:] = self.kappa * phi
        del fa

    def _jacobian(self, ts: PETSc.TS, t: float, U: PETSc.Vec, V: PETSc.Vec, A: PETSc.Vec, shift_v: float,
                  shift_a: float, J: PETSc.Mat, P: PETSc.Mat) -> None:
        self.work.jacobians += 1
        self.work.factorizations += 1
        q, lam = self._split(U)
        self._q.setArray(q)  # type: ignore[arg-type]  # (an array)
        self.p.set_moment_factors(t)
        self.system.set_matrix(self.p.iteration_values(self._q, shift_a, lam), 1.0, self.kappa, q)
        if P != J:
            P.setValuesCOO(self.system.values, PETSc.InsertMode.INSERT_VALUES)  # type: ignore[arg-type]
            P.assemble()

    def checkpoint_chunks(self) -> dict[str, np.ndarray]:
        """The TS state [q; μ] and its rate (global order: coordinates, then multipliers)
        and the committed material state, for a checkpoint (io/restart.py)."""
        U, V = self.ts.getSolution2()
        return {"ts_U": U.getArray(readonly=True).copy(), "ts_V": V.getArray(readonly=True).copy(),
                **self.p.material_chunks()}

    def run(self, observer: Observer, restart: Optional[Checkpoint] = None) -> tuple[int, int, bool]:
        """Integrate to t_end; observer(StepRecord) after each converged step (True stops);
        restart: a checkpoint (io/restart.Checkpoint) to continue from.  Returns (steps,
        iterations, stopped by the observer).  TS then starts afresh from (U, U̇) of the checkpoint: its start-up
        re-estimates the acceleration, so the continued run agrees with the uninterrupted
        one to the method's accuracy, not bit for bit (docs/guide/promises.md)."""
        U, V = self.system.rhs.duplicate(), self.system.rhs.duplicate()
        U.zeroEntries()
        V.zeroEntries()
        state = _Progress()
        if restart is None:
            lo, hi = self.p.asm.owned
            ua, va = U.getArray(), V.getArray()
            ua[:self.nloc] = self.p.asm.start.getArray(readonly=True)
            va[:self.nloc] = self.p.asm.start_velocity
            del ua, va
            self.p.q.setArray(self.p.asm.start.getArray(readonly=True))  # type: ignore[arg-type]  # (an array)
            self.p.v.setArray(self.p.asm.start_velocity)  # type: ignore[arg-type]
            # the start: history.csv's row 0, field step 0
            observer(StepRecord(0, 0.0, self.p.load_factor(0.0), 0, self.p.q, dynamics=self.p, next_dt=self.s.dt,
                                solver=self))
        else:
            U.setArray(restart.read("ts_U", U.getLocalSize()))  # type: ignore[arg-type]  # (an array)
            V.setArray(restart.read("ts_V", V.getLocalSize()))  # type: ignore[arg-type]
            self.p.restore_material(restart)
            meta = restart.meta
            state.steps, state.iterations = meta["step"], 0
            self.ts.setTime(meta["time"])
            self.ts.setStepNumber(meta["step"])
            self.ts.setTimeStep(meta["next_dt"])
            q, self.p.lam = self._split(U)
            self.p.q.setArray(q)  # type: ignore[arg-type]  # (an array)
            self.p.v.setArray(V.getArray(readonly=True)[:self.nloc])  # type: ignore[arg-type]
        self.ts.setSolution2(U, V)

        def post_step(ts: PETSc.TS) -> None:
            U1, V1 = ts.getSolution2()
            q, self.p.lam = self._split(U1)
            self.p.q.setArray(q)  # type: ignore[arg-type]  # (an array)
            self.p.v.setArray(V1.getArray(readonly=True)[:self.nloc])  # type: ignore[arg-type]
            self.p.asm.commit(self.p.q)
            its = ts.getSNES().getIterationNumber()
            h, left = ts.getTimeStep(), self.s.t_end - ts.getTime()
            if self._grow_back and h < self.s.dt and left > h:
                # after a cut-back (not after TS shortened the step to land on t_end):
                # double it back, never past t_end
                ts.setTimeStep(min(2.0 * h, self.s.dt, left))
            state.steps += 1
            state.iterations += its
            t = ts.getTime()
            while self._stops and self._stops[0] <= t + 1e-9 * h:
                self._stops.pop(0)
            if self._stops and t + ts.getTimeStep() > self._stops[0] - 1e-9 * h:
                ts.setTimeStep(self._stops[0] - t)        # land on the next output time or load kink
            tell_fallback(ts.getSNES().getKSP(), t, self.work, self.log)
            try:
                state.stopped = observer(StepRecord(state.steps, t, self.p.load_factor(t), its, self.p.q,
                                                       dynamics=self.p, next_dt=ts.getTimeStep(), solver=self))
            except BaseException as err:
                # an exception cannot cross TSSolve cleanly: stop TS at this step, re-raise after
                state.error = err
            if state.stopped or state.error is not None:
                reason = PETSc.TS.ConvergedReason.CONVERGED_USER
                ts.setConvergedReason(reason)  # type: ignore[arg-type]  # (an int: the stub asks its class)

        self.ts.setPostStep(post_step)
        try:
            self.ts.solve(U)
        finally:
            self.work.iterations += self.ts.getSNESIterations()     # rejected steps' too
        if state.error is not None:
            raise state.error
        if state.stopped:
            return state.steps, state.iterations, True
        reason = cast(int, self.ts.getConvergedReason())     # (an int; the stub names its class)
        if reason < 0:
            raise DynamicFailure(f"TS alpha2 stopped at t = {self.ts.getTime():.6g}: "
                                 f"{reason_name_of(PETSc.TS.ConvergedReason, reason)} (try a smaller dt, or "
                                 "-ts_adapt_type basic)")
        return state.steps, state.iterations, False

