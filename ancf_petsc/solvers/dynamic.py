"""Generalized-α time integration of the index-3 DAE (Arnold & Brüls 2007; Li et al.
§4.2, Eqs. 90-93).

M q̈ + F_int(q) + Φ_qᵀλ = Σ_k φ_k(t) F_k,  Φ(q) = 0, with the constant consistent mass M,
joint equations Φ with Lagrange multipliers λ (constraints/joints.py) and held
coordinates eliminated as in statics (rows replaced).  Parameters from ρ∞
(Chung-Hulbert): α_m = (2ρ∞-1)/(ρ∞+1), α_f = ρ∞/(ρ∞+1), γ = ½ + α_f - α_m,
β = ¼(γ + ½)².  Step (refs/generalized_alpha.md, Algorithm 1): predictor with
q̈_{n+1} = 0, λ_{n+1} = λ_n and the acceleration-like a_{n+1} = (α_f q̈_n - α_m a_n)/(1-α_m);
Newton on the equations at t_{n+1} (constraints enforced at t_{n+1}) with the iteration
matrix [β'M + K_t, Φ_qᵀ; Φ_q, 0] (β' = (1-α_m)/(h²β(1-α_f)), γ' = γ/(hβ)), scaled as in
saddle.py, updating q += Δq, q̇ += γ'Δq, q̈ += β'Δq, λ += Δλ; then
a_{n+1} += (1-α_f)/(1-α_m) q̈_{n+1}.  Consistent initial acceleration and multipliers from
[M, Φ_qᵀ; Φ_q, 0][q̈_0; λ_0] = [F(0) - F_int(q_0); 0] (the joints are linear, so
Φ̈ = Φ_q q̈).  Plastic history is committed per converged step; a failed Newton solve
halves the step (up to max_cutbacks times), and the step grows back by doubling towards
dt.
"""
import math
from typing import Callable, Optional, cast

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from ..constraints.distributed import DistributedJoints
from .problem import Checkpoint, DynamicAssembly
from .records import AnalysisFailure, Observer, StepRecord
from .reuse import ReusePolicy, Work, error_factor
from .saddle import SaddlePointSystem
from .sequential_lu import tell_fallback
from .settings import DynamicSettings
from .step_control import StepController, local_error_coefficient
from .time_functions import TimeFunction, parse_time_function

__all__ = ["DynamicFailure", "DynamicProblem", "GeneralizedAlpha", "GeneralizedAlphaSolver", "alpha_parameters",
           "landing_times", "run_adaptive", "run_dynamic"]


class DynamicFailure(AnalysisFailure):
    """A time step that could not be converged after its cut-backs."""


def alpha_parameters(rho_inf: float) -> tuple[float, float, float, float]:
    am = (2.0 * rho_inf - 1.0) / (rho_inf + 1.0)
    af = rho_inf / (rho_inf + 1.0)
    gamma = 0.5 + af - am
    beta = 0.25 * (gamma + 0.5) ** 2
    return am, af, gamma, beta


class DynamicProblem:
    """What both integrators share: the constant mass matrix (assembled once), the load
    groups and the rigid bodies' moments with their time functions, the joint equations
    with their multipliers λ, the state (q, q̇) and the quantities the probes ask of a
    dynamic run (kinetic energy, angular momentum, joint reactions)."""

    def __init__(self, assembler: DynamicAssembly, settings: DynamicSettings):
        self.asm = assembler
        self.s = settings
        self.mass_values = assembler.mass_values()
        self.M = assembler.matrix_from_values(self.mass_values, drop_zeros=True)
        lo, hi = assembler.owned
        self.groups: list[tuple[TimeFunction, PETSc.Vec]] = []
        for tf, vec in assembler.model.force_groups.items():
            v = assembler.x.duplicate()
            v.setArray(vec[lo:hi])
            self.groups.append((parse_time_function(tf), v))
        self.moment_functions = [parse_time_function(tf) for _, _, tf in assembler.model.moments]
        # the follower loads' (pressures') time functions, in the assembler's order
        self.follower_functions = [parse_time_function(load.time_function) for load in assembler.model.follower_loads]
        # every time function's kinks and jumps: the time stepping lands on them
        functions = [phi for phi, _ in self.groups] + self.moment_functions + self.follower_functions
        self.breakpoints = sorted({b for phi in functions for b in phi.breakpoints if b > 0.0})
        self.jumps = {b for phi in functions for b in phi.jumps}
        self.joints = DistributedJoints(assembler.model.joints, assembler.owned, assembler.comm,
                                        assembler.rigid_local, assembler.con_local)
        self.lam = np.zeros(self.joints.count)
        self.q, self.v, self.tmp = assembler.x.duplicate(), assembler.x.duplicate(), assembler.x.duplicate()
        self.force = assembler.x.duplicate()       # F(t) of the last evaluation
        # the times (and sides) self.force and the moments' φ are at
        self._force_at: Optional[tuple[float, bool]] = None
        self._moments_at: Optional[tuple[float, bool]] = None
        self.left_at: Optional[float] = None       # a jump the step in progress ends on: φ from the left there
        self.constraint_force = np.zeros(assembler.x.getLocalSize())   # Φ_qᵀλ of the last evaluation
        self.residual_moduli = True                # residuals keep the section moduli for a tangent at their q
        self.mqdd = assembler.x.duplicate()        # M q̈ of the last evaluation
        # Rayleigh damping C = α M + β K0 (K0 the tangent at the reference state, computed
        # once): constant, so its force C q̇ is one product per residual and its share of the
        # iteration matrix (γ/(βh)) C is added to the values (None: no damping)
        self.damping_values: Optional[np.ndarray] = None
        self.C: Optional[PETSc.Mat] = None
        self.damping_force = assembler.x.duplicate()
        rayleigh = settings.damping
        if rayleigh and (rayleigh["alpha"] or rayleigh["beta"]):
            factors = assembler.follower_factors.copy()
            assembler.follower_factors[:] = 0.0            # the structure's stiffness, not the loads'
            K0 = assembler.with_held_diagonal(assembler.tangent_values(assembler.X0, 1.0), 0.0)
            assembler.follower_factors[:] = factors
            values: np.ndarray = rayleigh["alpha"] * self.mass_values + rayleigh["beta"] * K0
            self.damping_values = values
            self.C = assembler.matrix_from_values(values)
        mpi = assembler.comm.tompi4py()
        # mean diagonal of M over the free coordinates: the scale of the constraint rows
        d = self.M.getDiagonal().getArray(readonly=True)
        self.mass_diag: float = mpi.allreduce(float(np.abs(d).sum())) / max(mpi.allreduce(int((d != 0).sum())), 1)
        # the length a step's local error is measured against (adaptive steps,
        # solvers/step_control.py): the model's size
        self.error_length: float = assembler.model.extent()

    def external_force(self, t: float, out: PETSc.Vec, x: Optional[PETSc.Vec] = None) -> PETSc.Vec:
        """out := Σ_k φ_k(t) F_k (+ the rigid bodies' moments at the state x, if given)."""
        out.zeroEntries()
        for phi, v in self.groups:
            out.axpy(self.history(phi, t), v)
        if x is not None and self.asm.moments:
            self.set_moment_factors(t)
            fm, _ = self.asm.moment_forces(x, tangent=False)
            oa = out.getArray()
            np.add.at(oa, self.asm.rigid_local.ravel(), fm.ravel())
            del oa
        return out

    def history(self, phi: TimeFunction, t: float) -> float:
        """φ(t), from the left at the jump the step in progress ends on (left_at)."""
        return phi.left(t) if t == self.left_at else phi(t)

    def set_moment_factors(self, t: float) -> None:
        """The moments' time functions at t, for the assembler."""
        at = (t, t == self.left_at)
        if at != self._moments_at:
            self.asm.set_moment_factors([self.history(phi, t) for phi in self.moment_functions])
            if self.follower_functions:
                self.asm.follower_factors[:] = [self.history(phi, t) for phi in self.follower_functions]
            self._moments_at = at

    def _external(self, t: float) -> None:
        """self.force := F(t) and the moments' φ_k(t), for the assembler's residual (once per
        time: a step's Newton iterations share them)."""
        at = (t, t == self.left_at)
        if at != self._force_at:
            self.external_force(t, self.force)
            self._force_at = at
        self.set_moment_factors(t)

    def equations_of_motion(self, q: PETSc.Vec, qdd: PETSc.Vec, lam: np.ndarray, t: float, r: PETSc.Vec,
                            v: Optional[PETSc.Vec] = None) -> None:
        """r := M q̈ + C q̇ + F_int(q) + Φ_qᵀλ - F(t) on free rows, s (q - q̄) on held ones
        (Li et al. Eq. 90, the rows of q; C the Rayleigh damping, with v = q̇)."""
        self._external(t)
        self.asm.residual(q, r, 1.0, force=self.force, moduli=self.residual_moduli)
        self.M.mult(qdd, self.mqdd)            # kept: the convergence test's |M q̈| (no second product)
        r.axpy(1.0, self.mqdd)
        if self.C is not None:
            self.C.mult(v if v is not None else self.v, self.damping_force)
            r.axpy(1.0, self.damping_force)
        if self.joints.count:
            cf = self.constraint_force             # kept: the convergence test's |Φ_qᵀλ|
            cf[:] = 0.0
            self.joints.add_force(cf, lam, x_owned=q.getArray(readonly=True))
            ra = r.getArray()
            ra += cf
            del ra

    def iteration_values(self, q: PETSc.Vec, mass_factor: float, lam: np.ndarray,
                         damping_factor: float = 0.0) -> np.ndarray:
        """COO values of the structural block K_t(q) + mass_factor·M (+ damping_factor·C,
        + the rigid bodies' Σλ∂²Φ) of the iteration matrix, on the assembler's pattern."""
        values: np.ndarray = self.asm.tangent_values(q, 1.0) + mass_factor * self.mass_values
        if self.damping_values is not None:
            values += damping_factor * self.damping_values
        if self.asm.rigid:                   # (Φ_qᵀλ)_q of the rigid bodies' constraints
            self.asm.add_rigid_values(values, self.joints.hessian_values(lam),
                                      self.joints.pair_hessian_values(lam))
        return values

    def load_factor(self, t: float) -> float:
        """φ(t) of the first load group: history.csv's load_factor column in dynamics."""
        return self.groups[0][0](t) if self.groups else 0.0

    def joint_reaction(self, out: PETSc.Vec) -> PETSc.Vec:
        """out := -Φ_qᵀλ, the joints' forces on the bodies (generalised, per coordinate)."""
        out.zeroEntries()
        if self.joints.count:
            oa = out.getArray()
            self.joints.add_force(oa, self.lam, -1.0, x_owned=self.q.getArray(readonly=True))
            del oa
        return out

    def material_chunks(self) -> dict[str, np.ndarray]:
        """The committed plastic history (element order) and the plastic work per block
        (summed over the ranks, on rank 0) for a checkpoint."""
        first = self.asm.comm.getRank() == 0
        work = self.asm.comm.tompi4py().allreduce(np.array([lb.work_plastic for lb in self.asm.blocks]))
        out = {"work_plastic": work if first else np.zeros(0)}
        for i, lb in enumerate(self.asm.blocks):
            out[f"history_{i}"] = lb.history_state()
        return out

    def restore_material(self, checkpoint: Checkpoint) -> None:
        work = checkpoint.read("work_plastic", None)
        first = self.asm.comm.getRank() == 0
        for i, lb in enumerate(self.asm.blocks):
            # the plastic work is a sum over elements: the whole of it on rank 0
            lb.restore_history(checkpoint.read(f"history_{i}", lb.history_state().size),
                               work[i] if first else 0.0)

    def kinetic_energy_share(self) -> float:
        """This rank's share of ½ q̇ᵀMq̇ (the rows it owns; the probes reduce it)."""
        self.M.mult(self.v, self.tmp)
        return 0.5 * float(self.tmp.getArray(readonly=True) @ self.v.getArray(readonly=True))


class GeneralizedAlpha:
    """Our generalized-α integrator of a DynamicProblem (the state it advances lives there:
    q, q̇, λ; the acceleration q̈ and the acceleration-like a are the integrator's)."""

    def __init__(self, problem: DynamicProblem, settings: DynamicSettings, log: Callable[..., None] = print,
                 work: Optional[Work] = None):
        self.p = problem
        self.s = settings
        assembler = problem.asm
        self.log = log
        x = assembler.x
        self.qdd, self.a = x.duplicate(), x.duplicate()
        self.r, self.inc, self.dq = x.duplicate(), x.duplicate(), x.duplicate()
        # the step's iterates (work vectors: no Vec is created on the hot path)
        self.q1, self.v1, self.qdd1, self.a1 = x.duplicate(), x.duplicate(), x.duplicate(), x.duplicate()
        self.qdd_prev = x.duplicate()                # q̈_{n-1} and its step (predictor "extrapolate")
        self._h_prev: Optional[float] = None
        self.am, self.af, self.gamma, self.beta = alpha_parameters(settings.rho_inf)
        self.error_coefficient = local_error_coefficient(self.gamma, self.beta)
        self._lam1 = self.p.lam                      # λ_{n+1} of the step just solved (trial)
        # the adaptive runs' step controller (run_adaptive): its state travels with the checkpoints
        self.controller: Optional[StepController] = None
        self.policy = ReusePolicy.for_settings(settings)
        # a kept matrix: most residuals are not followed by a tangent at their iterate
        problem.residual_moduli = not self.policy.modified
        self.work = work if work is not None else Work()
        self.system = SaddlePointSystem(assembler, self.p.joints, work=self.work)
        self._reduction = np.zeros(8 + self.p.joints.count)
        self._inc = np.zeros(x.getLocalSize())
        self._mpi = assembler.comm.tompi4py()

    def _measure(self, q1: PETSc.Vec, lam1: np.ndarray) -> tuple[float, float, float, float, float, np.ndarray]:
        """Everything an iteration's tests need, in one reduction (one collective per
        Newton iteration instead of nine: on 2 ranks each waited for the slower rank):
        |r| after the residual at (q1, λ1), the size of the forces in play |M q̈| + |F| +
        |reactions| + |Φ_qᵀλ|, |q1 - q_n|, |q1|, |δq| of the last correction (self.dq)
        and Φ(q1).  Returns (|r|, force scale, |q1 - q_n|, |q1|, |δq|, Φ)."""
        p = self.p
        joints = p.joints
        r = self.r.getArray(readonly=True)
        qa = q1.getArray(readonly=True)
        mqdd = p.mqdd.getArray(readonly=True)
        force = p.force.getArray(readonly=True)
        reaction = p.asm.reaction.getArray(readonly=True)[p.asm.con_local]
        buf = self._reduction
        buf[0] = r @ r
        buf[1] = mqdd @ mqdd
        buf[2] = force @ force
        buf[3] = reaction @ reaction
        if joints.count:
            buf[4] = p.constraint_force @ p.constraint_force      # Φ_qᵀλ1 at q1 (equations_of_motion)
        inc = np.subtract(qa, p.q.getArray(readonly=True), out=self._inc)
        buf[5] = inc @ inc
        buf[6] = qa @ qa
        dq = self.dq.getArray(readonly=True)
        buf[7] = dq @ dq
        buf[8:] = joints.residual_share(qa)
        if p.asm.comm.getSize() > 1:
            self._mpi.Allreduce(buf.copy(), buf)
        norms = np.sqrt(buf[:8])
        return (float(norms[0]), float(norms[1] + norms[2] + norms[3] + norms[4]), float(norms[5]), float(norms[6]),
                float(norms[7]), buf[8:].copy())

    def initialize(self) -> None:
        self.p.asm.start.copy(self.p.q)
        self.p.v.setArray(self.p.asm.start_velocity)  # type: ignore[arg-type]  # (an array)
        self.accelerations_at(0.0, consistent_velocities=True)

    def restart_after_jump(self, t: float) -> None:
        """The step just ended on a jump of a load's history (from the left): the
        accelerations and multipliers anew at t from the right, the scheme's acceleration
        variable a restarted with them (as at t = 0): each step then integrates a smooth load."""
        self.accelerations_at(t)
        self._h_prev = None                    # (the "extrapolate" predictor's q̈_{n-1}: across the jump, none)

    def accelerations_at(self, t: float, consistent_velocities: bool = False) -> None:
        """q̈, λ and a from the equations of motion at the state (q, q̇) and time t (the
        mass matrix factored; held coordinates do not accelerate); consistent_velocities:
        first q̇ made to satisfy the joints' velocity equations Φ_q q̇ = 0 (the start)."""
        values = self.p.asm.with_held_diagonal(self.p.mass_values, self.p.mass_diag)
        c = self.p.mass_diag
        self.system.set_matrix(values, 1.0, c, self.p.q.getArray(readonly=True))
        self.policy.invalidate()               # the factorisation is the mass matrix's now
        self.work.factorizations += 1
        if consistent_velocities and self.p.joints.count:
            self._make_velocities_consistent(c)
        self.qdd.zeroEntries()
        self.p.lam[:] = 0.0
        self.p.equations_of_motion(self.p.q, self.qdd, self.p.lam, t, self.r)
        ra = self.r.getArray()
        ra[self.p.asm.con_local] = 0.0        # held coordinates: q̈ = 0
        # acceleration level: Φ_q q̈ = -(Φ_q q̇)_q q̇ (solve's right-hand side is -c Φ)
        phi = self.p.joints.velocity_term(self.p.q.getArray(readonly=True), self.p.v.getArray(readonly=True))
        dq, dlam = self.system.solve(ra, phi, 1.0, c)
        del ra
        self._tell_fallback(t)
        self.qdd.setArray(dq)  # type: ignore[arg-type]  # (an array)
        self.p.lam += dlam
        self.qdd.copy(self.a)

    def _make_velocities_consistent(self, c: float) -> None:
        """q̇ += Δq̇, the least change in kinetic energy that satisfies Φ_q (q̇ + Δq̇) = 0
        (M Δq̇ + Φ_qᵀμ = 0, the mass matrix's saddle system factored already): the index-3
        start needs velocities on the constraints, else they oscillate from step to step at
        ρ∞ = 1 and Newton labours.  Φ_q q̇ by central differences of Φ along q̇, exact for
        the joints (linear) and the rigid bodies' normality (quadratic)."""
        size = cast(float, self.p.v.norm(PETSc.NormType.NORM_INFINITY))         # (collective)
        if size == 0.0:
            return
        q = self.p.q.getArray(readonly=True)
        v = self.p.v.getArray(readonly=True)
        eps = 1.0 / size
        rate = (self.p.joints.residual(q + eps * v) - self.p.joints.residual(q - eps * v)) / (2.0 * eps)
        # round-off of the differences: 1e-12 of the velocities times the coordinates' size
        if np.abs(rate).max(initial=0.0) <= 1e-12 * size * max(1.0, cast(float, self.p.q.norm(PETSc.NormType.NORM_INFINITY))):
            return
        dv, _ = self.system.solve(np.zeros(self.p.asm.x.getLocalSize()), rate, 1.0, c)
        self.log(f"the initial velocities were made consistent with the joints (|Φ_q q̇| was "
                 f"{np.abs(rate).max():.3g}; the least change of the kinetic energy)")
        va = self.p.v.getArray()
        va += dv
        del va

    def _tell_fallback(self, t: float) -> None:
        tell_fallback(self.system.ksp, t, self.work, self.log)

    def _state_vectors(self) -> dict[str, PETSc.Vec]:
        return {"q": self.p.q, "v": self.p.v, "qdd": self.qdd, "a": self.a}

    def checkpoint_chunks(self) -> dict[str, np.ndarray]:
        """This rank's parts of the integrator state and of the committed material state,
        in the global order (io/restart.py: rank-count independent)."""
        first = self.p.asm.comm.getRank() == 0
        out = {name: vec.getArray(readonly=True).copy() for name, vec in self._state_vectors().items()}
        out["lam"] = self.p.lam.copy() if first else np.zeros(0)
        # the predictor "extrapolate"'s history: q̈_{n-1} and its step (0: none)
        out["qdd_prev"] = self.qdd_prev.getArray(readonly=True).copy()
        out["h_prev"] = np.array([self._h_prev or 0.0]) if first else np.zeros(0)
        if self.controller is not None:
            out["step_controller"] = self.controller.state() if first else np.zeros(0)
        return {**out, **self.p.material_chunks()}

    def restore(self, checkpoint: Checkpoint) -> None:
        """Continue from a checkpoint written on any number of ranks."""
        from .options import SolverOptionError
        for name, vec in self._state_vectors().items():
            vec.setArray(checkpoint.read(name, vec.getLocalSize()))  # type: ignore[arg-type]  # (an array)
        # (a checkpoint written before the predictor "extrapolate" existed has no history of it)
        qdd_prev = checkpoint.read_or("qdd_prev", self.qdd_prev.getLocalSize(), None)
        h_prev = 0.0 if qdd_prev is None else float(checkpoint.read("h_prev", None)[0])
        if qdd_prev is not None:
            self.qdd_prev.setArray(qdd_prev)
        self._h_prev = h_prev if h_prev > 0 else None
        if self.controller is not None:
            state = checkpoint.read_or("step_controller", None, None)
            if state is None:
                raise SolverOptionError("the checkpoint was written by a run with fixed time steps; this scene's "
                                        "steps are adaptive (analysis.adaptive)")
            self.controller.restore(state)
        lam = checkpoint.read("lam", None)
        if lam.size != self.p.joints.count:
            raise SolverOptionError(f"the checkpoint holds {lam.size} joint multipliers, this scene has "
                                    f"{self.p.joints.count}")
        self.p.lam = lam
        self.p.restore_material(checkpoint)
        self.policy.invalidate()

    def iteration_factors(self, h: float) -> tuple[float, float, float, float]:
        """(β', γ', s, c) of a step of size h: q̈ += β'Δq and q̇ += γ'Δq, the row scaling
        s = βh² and the constraint rows' scale c of the iteration matrix (saddle.py)."""
        am, af, gamma, beta = self.am, self.af, self.gamma, self.beta
        s = beta * h * h
        return ((1.0 - am) / (h * h * beta * (1.0 - af)), gamma / (h * beta), s,
                s * self.p.asm.con_scale + (1.0 - am) / (1.0 - af) * self.p.mass_diag)

    def trial(self, t: float, h: float, predictor: str = "acceleration") -> int:
        """Solve the step from t to t + h into the step's iterates (q1, v1, q̈1, a1, λ1),
        the state untouched until accept(); returns iterations or raises DynamicFailure.

        predictor "acceleration": Newton starts from Algorithm 1's extrapolation (q̈ = 0,
        a from a_n and q̈_n); "constant": where q̈_{n+1} = q̈_n; "extrapolate": where
        q̈_{n+1} = 2 q̈_n - q̈_{n-1} (the step before of the same h; "constant" otherwise);
        "velocity": from q_n + h q̇_n; "none": from q_n.  All but the first
        keep q̇ and q̈ consistent with the shifted start (q̇ += γ'Δ, q̈ += β'Δ), so only
        Newton's starting point changes, not the scheme.  A point load on a plastic
        membrane (§5.3) shows why both are needed: the consistent mass spreads the load's
        initial acceleration into an oscillating field whose extrapolation pushes the
        loaded corner deep into spurious plastic flow, and Newton chatters (3662
        iterations in 470 steps with cut-backs, against 472 iterations in 200 steps from
        q_n), while on smooth motions the extrapolation saves iterations (the §5.4
        pendulum: 2173 against 3020)."""
        am, af, gamma, beta = self.am, self.af, self.gamma, self.beta
        q, v, qdd, a = self.p.q, self.p.v, self.qdd, self.a
        q1, v1, qdd1, a1 = self.q1, self.v1, self.qdd1, self.a1
        q.copy(q1)
        v.copy(v1)
        lam1 = self.p.lam.copy()
        # predictor
        qdd1.zeroEntries()
        a.copy(a1)
        a1.scale(-am / (1.0 - am))
        a1.axpy(af / (1.0 - am), qdd)
        v1.axpy(h * (1.0 - gamma), a)
        v1.axpy(h * gamma, a1)
        q1.axpy(h, v)
        q1.axpy(h * h * (0.5 - beta), a)
        q1.axpy(h * h * beta, a1)
        bp, gp, s, c = self.iteration_factors(h)
        tn = t + h
        dqv = self.dq
        if predictor == "extrapolate" and self._h_prev != h:
            predictor = "constant"        # first step, or h changed (a cut-back): no history of this h
        if predictor in ("constant", "extrapolate"):
            # Newton starts where q̈_{n+1} = q̈_n ("constant") or 2 q̈_n - q̈_{n-1} ("extrapolate")
            self.inc.set(0.0)
            if predictor == "constant":
                self.inc.axpy(1.0 / bp, qdd)
            else:
                self.inc.axpy(2.0 / bp, qdd)
                self.inc.axpy(-1.0 / bp, self.qdd_prev)
            q1.axpy(1.0, self.inc)
            v1.axpy(gp, self.inc)
            qdd1.axpy(bp, self.inc)
        elif predictor != "acceleration":
            self.inc.waxpy(-1.0, q1, q)
            if predictor == "velocity":
                self.inc.axpy(h, v)
            q1.axpy(1.0, self.inc)
            v1.axpy(gp, self.inc)
            qdd1.axpy(bp, self.inc)
        policy, work = self.policy, self.work
        policy.new_step()
        r_prev, alpha, backtracks = math.inf, 1.0, 0
        kept = False              # the last correction came from a matrix built at an earlier iterate
        corrected = False         # self.dq holds the last full correction (its size enters the test)
        dlam = np.zeros(self.p.joints.count)
        for it in range(self.s.max_iterations + 1):
            self.p.equations_of_motion(q1, qdd1, lam1, tn, self.r, v=v1)
            work.residuals += 1
            rnorm, scale, inc_norm, q_norm, dq_last, phi = self._measure(q1, lam1)
            if it > 0 and (not math.isfinite(rnorm) or rnorm > r_prev) and it < self.s.max_iterations:
                if kept:
                    # a kept matrix pushed the iterate off: undo its correction, rebuild there
                    q1.axpy(-1.0, dqv)
                    v1.axpy(-gp, dqv)
                    qdd1.axpy(-bp, dqv)
                    lam1 -= dlam
                    policy.invalidate()
                    kept, r_prev, corrected = False, math.inf, False
                    continue
                if backtracks < 6:
                    # the full Newton correction made the residual grow (yield fronts jumping
                    # under a sudden load, Li et al. §5.3): take half of it back, and again
                    alpha *= 0.5
                    q1.axpy(-alpha, dqv)
                    v1.axpy(-alpha * gp, dqv)
                    qdd1.axpy(-alpha * bp, dqv)
                    lam1 -= alpha * dlam
                    backtracks += 1
                    continue
            if not math.isfinite(rnorm):
                raise DynamicFailure("non-finite residual")
            rate = rnorm / r_prev if math.isfinite(r_prev) and r_prev > 0 else None
            r_prev, alpha, backtracks = rnorm, 1.0, 0
            dq_norm = dq_last if corrected else math.inf
            # converged: force residual small against the forces in play, or (at the
            # round-off floor of stiff problems) the last correction small against the
            # step's displacement increment — with a kept matrix the correction times
            # ρ/(1-ρ) (reuse.py); and the joints closed (to the increment's tolerance or
            # to the coordinates' round-off)
            dq_err = dq_norm * (error_factor(rate) if kept and rate else 1.0)
            phi_ok = (not phi.size or math.sqrt(phi @ phi) <= max(self.s.tolerance * inc_norm, 1e-13 * q_norm))
            if phi_ok and (rnorm <= self.s.tolerance * scale
                           or dq_err <= self.s.tolerance * inc_norm
                           or dq_err <= 1e-13 * q_norm):          # corrections at the coordinates' round-off
                break
            if it == self.s.max_iterations:
                raise DynamicFailure(f"no convergence in {it} iterations (residual {rnorm:.3e}, "
                                     f"joint residual {np.linalg.norm(phi):.3e})")
            if policy.rebuild(h, rate):
                values = self.p.iteration_values(q1, bp, lam1, damping_factor=gp)
                self.p.asm.event_assembly.begin()
                try:
                    self.system.set_matrix(values, s, c, q1.getArray(readonly=True))
                except np.linalg.LinAlgError as err:       # (an iterative solve of the multipliers' columns)
                    policy.invalidate()
                    raise DynamicFailure(str(err)) from None
                finally:
                    self.p.asm.event_assembly.end()
                policy.built(h)
                work.jacobians += 1
                work.factorizations += 1
                kept = False
            else:
                policy.used()
                kept = True
            try:
                dq, dlam = self.system.solve(self.r.getArray(readonly=True), phi, s, c)
            except np.linalg.LinAlgError as err:
                policy.invalidate()
                raise DynamicFailure(str(err)) from None
            if not kept:
                self._tell_fallback(t)       # a new matrix is factored at its first solve
            work.iterations += 1
            dqv.setArray(dq)  # type: ignore[arg-type]  # (an array)
            corrected = True
            q1.axpy(1.0, dqv)
            v1.axpy(gp, dqv)
            qdd1.axpy(bp, dqv)
            lam1 += dlam
        a1.axpy((1.0 - af) / (1.0 - am), qdd1)
        self._lam1 = lam1
        return it

    def local_error(self, h: float, inverse_scale: float) -> float:
        """The error norm ‖e‖ of the step just solved (solvers/step_control.py): the
        estimate e = c h² (a_{n+1} - a_n), filtered through the step's iteration matrix,
        e_f = (K_t + β'M)⁻¹ β'M e (the factorisation in hand: one more solve), then
        max_i |e_f,i| · inverse_scale over every rank (inverse_scale: 1 / (tolerance ℓ), ℓ
        the model's size)."""
        e = self.inc
        e.waxpy(-1.0, self.a, self.a1)
        e.scale(self.error_coefficient * h * h)
        bp, _, s, c = self.iteration_factors(h)
        self.p.M.mult(e, self.r)
        self.r.scale(bp)
        ra = self.r.getArray()
        ra[self.p.asm.con_local] = 0.0             # held coordinates: no error
        del ra
        filtered, _ = self.system.solve(self.r.getArray(readonly=True), np.zeros(self.p.joints.count), s, c)
        local = float(np.abs(filtered).max(initial=0.0)) * inverse_scale
        return float(self._mpi.allreduce(local, op=MPI.MAX)) if self.p.asm.comm.getSize() > 1 else local

    def accept(self, h: float) -> None:
        """Make the step just solved (trial) the state: the plastic history committed."""
        self.p.asm.commit(self.q1)
        self.qdd.copy(self.qdd_prev)
        self._h_prev = h
        self.q1.copy(self.p.q)
        self.v1.copy(self.p.v)
        self.qdd1.copy(self.qdd)
        self.a1.copy(self.a)
        self.p.lam = self._lam1

    def step(self, t: float, h: float, predictor: str = "acceleration") -> int:
        """Advance from t to t + h (trial, then accept); returns iterations or raises
        DynamicFailure (state kept)."""
        its = self.trial(t, h, predictor)
        self.accept(h)
        return its


def _start(ga: GeneralizedAlpha, observer: Observer, restart: Optional[Checkpoint], h: float) -> tuple[float, float, int]:
    """(t, the next step, steps taken) at the start of a run: the consistent start reported
    as history.csv's row 0 and field step 0 (next step h), or the checkpoint's state."""
    if restart is not None:
        ga.restore(restart)
        return restart.meta["time"], restart.meta["next_dt"], restart.meta["step"]
    ga.initialize()
    p = ga.p
    observer(StepRecord(0, 0.0, p.load_factor(0.0), 0, p.q, dynamics=p, next_dt=h, solver=ga))
    return 0.0, h, 0


def _with_retry(solve: Callable[[float, float, str], int], ga: GeneralizedAlpha, t: float, h: float,
                predictor: str, k: int, log: Callable[..., None]) -> int:
    """solve(t, h, predictor) (a step or a trial); after a failure, the same step once more
    from q_n (see GeneralizedAlpha.trial) with a new matrix."""
    try:
        return solve(t, h, predictor)
    except DynamicFailure as err:
        if predictor == "none":
            raise
        ga.policy.invalidate()
        log(f"step {k + 1} at t = {t:.6g}: {err}; retrying from the last state")
        return solve(t, h, "none")


def _cut_back(cutbacks: int, max_cutbacks: int, k: int, t: float, h: float, err: DynamicFailure,
              log: Callable[..., None]) -> float:
    """The halved step after a failure (the cutbacks-th in a row), or DynamicFailure past
    max_cutbacks."""
    if cutbacks > max_cutbacks:
        raise DynamicFailure(f"step {k + 1} at t = {t:.6g} failed after {cutbacks - 1} cut-backs: {err}") from None
    log(f"step {k + 1} at t = {t:.6g}: {err}; halving the time step to {h / 2.0:.4g}")
    return h / 2.0


def run_dynamic(analysis: DynamicSettings, problem: "DynamicProblem", observer: Observer,
                log: Callable[..., None] = print, restart: Optional[Checkpoint] = None, work: Optional[Work] = None,
                renew_every: Optional[int] = None) -> tuple[int, int, bool]:
    """Integrate to t_end; observer(StepRecord) after each converged step (True stops).
    problem: the DynamicProblem of the run (built once by the analysis, analyses.py);
    restart: a checkpoint (io/restart.Checkpoint) to continue from; work: a reuse.Work
    that counts what the run spends; renew_every: the modified Newton's matrix is renewed
    at the steps k·renew_every (the field steps, where checkpoints are written: a run
    continued from one builds its matrix there too, and repeats the uninterrupted run).
    Returns (steps, iterations, stopped by the observer)."""
    ga = GeneralizedAlpha(problem, analysis, log=log, work=work)
    dt = analysis.dt
    t, h, k = _start(ga, observer, restart, dt)
    total, cutbacks = 0, 0
    t_end = analysis.t_end
    predictor = analysis.predictor
    breakpoints = [b for b in problem.breakpoints if b < t_end]
    while t_end - t > 1e-9 * dt:
        h = min(h, t_end - t)
        # a step that would pass a kink or jump of a load's history ends on it instead (the
        # clock set to it exactly: the impulse of pulse(T) is then T, not T ± a step)
        while breakpoints and breakpoints[0] <= t + 1e-9 * dt:
            breakpoints.pop(0)
        landing = bool(breakpoints) and t + h >= breakpoints[0] - 1e-9 * dt
        if landing:
            h = breakpoints[0] - t
        # a jump: the step ending on it sees the history from the left
        problem.left_at = breakpoints[0] if landing and breakpoints[0] in problem.jumps else None
        # the last step ends at t_end exactly: the sum of n steps of dt falls short of n·dt
        # by round-off (0.3 s in steps of 1e-4: by 5e-14 s), and a sliver step of that
        # size, with the scheme's 1/h² factors, would be pure round-off noise.  A shortfall
        # at round-off level only moves the clock (h stays dt: a run stopped there and
        # continued by --restart repeats the uninterrupted one bit for bit); a larger one,
        # still under 1e-6 dt, stretches the last step.
        last = t_end - t - h < 1e-6 * dt
        if last and t_end - t - h > 1e-9 * dt:
            h = t_end - t
        if renew_every and k % renew_every == 0:
            ga.policy.invalidate()
        try:
            its = _with_retry(ga.step, ga, t, h, predictor, k, log)
        except DynamicFailure as err:
            cutbacks += 1
            h = _cut_back(cutbacks, analysis.max_cutbacks, k, t, h, err, log)
            continue
        cutbacks = 0
        t = t_end if last else (breakpoints[0] if landing else t + h)
        if problem.left_at is not None:
            problem.left_at = None
            ga.restart_after_jump(t)
        k += 1
        total += its
        h = dt if landing else min(2.0 * h, dt)
        if observer(StepRecord(k, t, ga.p.load_factor(t), its, ga.p.q, dynamics=ga.p, next_dt=h, solver=ga)):
            return k, total, True
    return k, total, False


def landing_times(problem: "DynamicProblem", t_end: float,
                   output_interval: Optional[float]) -> tuple[list[float], set[float]]:
    """The times an adaptive run's steps end on exactly (the load histories' kinks and jumps,
    the field output times k·output_interval, t_end), and the output times among them."""
    outputs = {t_end}
    if output_interval:
        outputs |= {k * output_interval for k in range(1, int(t_end / output_interval * (1 + 1e-12)) + 1)
                    if k * output_interval < t_end * (1 - 1e-12)}
    breaks = {b for b in problem.breakpoints if b < t_end * (1 - 1e-12)}
    return sorted(outputs | breaks), outputs


def run_adaptive(analysis: DynamicSettings, problem: "DynamicProblem", observer: Observer,
                 log: Callable[..., None] = print, restart: Optional[Checkpoint] = None, work: Optional[Work] = None,
                 output_interval: Optional[float] = None,
                 controller: Optional[StepController] = None) -> tuple[int, int, bool]:
    """Integrate to t_end with steps chosen by the local error estimate
    (solvers/step_control.py): analysis.adaptive = {tolerance, dt_min, dt_max}, the first
    step analysis.dt.  Every step lands on the next of landing_times exactly: the interval
    to it is cut into equal steps no longer than the controller's proposal (so that the
    factored matrix of a kept step size serves the whole interval), the clock set to the
    landing time (round-off of the sum of steps moves the clock only).  The modified
    Newton's matrix is renewed at the field output times (where checkpoints are written: a
    run continued from one builds its matrix there too, and repeats the uninterrupted run).
    A Newton failure halves the step as in run_dynamic; a step over the tolerance is
    rejected and retried shorter (not a cut-back).  Returns (steps, iterations, stopped by
    the observer)."""
    ga = GeneralizedAlpha(problem, analysis, log=log, work=work)
    t_end = analysis.t_end
    if controller is None:
        controller = StepController.from_spec(analysis.adaptive or {}, t_end)
    ga.controller = controller
    inverse_scale = 1.0 / (controller.tolerance * problem.error_length)
    t, h, k = _start(ga, observer, restart, min(analysis.dt, controller.dt_max))
    stops, outputs = landing_times(problem, t_end, output_interval)
    stops = [s for s in stops if s > t * (1 + 1e-12)]
    total, cutbacks, renew = 0, 0, True
    predictor = analysis.predictor
    while stops:
        target = stops[0]
        remaining = target - t
        # equal steps to the landing time, none longer than the proposal; a step within
        # round-off of the proposal keeps it exactly (the matrix's key)
        n = max(1, math.ceil(remaining / h * (1.0 - 1e-9)))
        if abs(remaining / n - h) > 1e-9 * h:
            h = remaining / n
        landing = n == 1
        problem.left_at = target if landing and target in problem.jumps else None
        if renew:
            ga.policy.invalidate()
            renew = False
        try:
            its = _with_retry(ga.trial, ga, t, h, predictor, k, log)
        except DynamicFailure as err:
            cutbacks += 1
            h = _cut_back(cutbacks, analysis.max_cutbacks, k, t, h, err, log)
            controller.rejected_last = True
            continue
        accepted, h_next = controller.decide(h, ga.local_error(h, inverse_scale))
        total += its
        if not accepted:
            h = h_next
            continue
        ga.accept(h)
        cutbacks = 0
        if landing:
            t = target
            stops.pop(0)
            renew = target in outputs
        else:
            t += h
        if problem.left_at is not None:
            problem.left_at = None
            ga.restart_after_jump(t)
        k += 1
        h = h_next
        if observer(StepRecord(k, t, problem.load_factor(t), its, problem.q, dynamics=problem, next_dt=h, solver=ga)):
            return k, total, True
    return k, total, False


class GeneralizedAlphaSolver:
    """Our generalized-α over the run (run_dynamic) as a problem.Solver."""

    def __init__(self, problem: DynamicProblem, settings: DynamicSettings, log: Callable[..., None] = print,
                 work: Optional[Work] = None, renew_every: Optional[int] = None,
                 output_interval: Optional[float] = None):
        """renew_every: fixed steps, the steps k·renew_every where the matrix is renewed;
        output_interval: adaptive steps, the field output times' spacing (landed on)."""
        self.problem, self.settings, self.log, self.work, self.renew_every = problem, settings, log, work, renew_every
        self.output_interval = output_interval
        # adaptive steps: the step controller (its counts for run.json, its warning for the reason)
        self.controller = (StepController.from_spec(settings.adaptive, settings.t_end) if settings.adaptive
                           else None)

    def run(self, observer: Observer, resume: Optional[Checkpoint] = None) -> tuple[int, int, bool]:
        if self.settings.adaptive:
            return run_adaptive(self.settings, self.problem, observer, log=self.log, restart=resume, work=self.work,
                                output_interval=self.output_interval, controller=self.controller)
        return run_dynamic(self.settings, self.problem, observer, log=self.log, restart=resume, work=self.work,
                           renew_every=self.renew_every)
