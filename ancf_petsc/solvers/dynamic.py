"""Generalized-α time integration (Arnold & Brüls 2007; Li et al. §4.2, Eqs. 90-93).

M q̈ + F_int(q) = Σ_k φ_k(t) F_k with the constant consistent mass M, held coordinates
eliminated as in statics (rows replaced).  Parameters from ρ∞ (Chung-Hulbert):
α_m = (2ρ∞-1)/(ρ∞+1), α_f = ρ∞/(ρ∞+1), γ = ½ + α_f - α_m, β = ¼(γ + ½)².
Step (refs/generalized_alpha.md, Algorithm 1): predictor with q̈_{n+1} = 0 and the
acceleration-like a_{n+1} = (α_f q̈_n - α_m a_n)/(1 - α_m); Newton on the equations at
t_{n+1} with the iteration matrix β' M + K_t (β' = (1-α_m)/(h²β(1-α_f)),
γ' = γ/(hβ)), updating q += Δq, q̇ += γ'Δq, q̈ += β'Δq; then a_{n+1} += (1-α_f)/(1-α_m)
q̈_{n+1}.  Initial acceleration from M q̈_0 = F(0) - F_int(q_0).  Plastic history is
committed per converged step; a failed Newton solve halves the step (up to
max_cutbacks times), and the step grows back by doubling towards dt.
Lagrange-multiplier joints are not part of this version.
"""
import math
import re
from dataclasses import dataclass

from petsc4py import PETSc


class DynamicFailure(RuntimeError):
    pass


def time_function(text):
    """'constant' | 'ramp(T)' | 'pulse(T)' -> φ(t)."""
    if text == "constant":
        return lambda t: 1.0
    kind, T = re.match(r"^(ramp|pulse)\(\s*([^)]+)\)$", text).groups()
    T = float(T)
    if kind == "ramp":
        return lambda t: min(max(t / T, 0.0), 1.0)
    return lambda t: 1.0 if t < T else 0.0


def alpha_parameters(rho_inf):
    am = (2.0 * rho_inf - 1.0) / (rho_inf + 1.0)
    af = rho_inf / (rho_inf + 1.0)
    gamma = 0.5 + af - am
    beta = 0.25 * (gamma + 0.5) ** 2
    return am, af, gamma, beta


@dataclass
class Step:
    step: int
    time: float
    iterations: int


class GeneralizedAlpha:
    def __init__(self, assembler, settings, log=print):
        self.asm = assembler
        self.s = settings
        self.log = log
        self.M = assembler.mass_matrix()
        self.groups = []
        for tf, vec in assembler.model.force_groups.items():
            v = assembler.x.duplicate()
            lo, hi = assembler.owned
            v.setArray(vec[lo:hi])
            self.groups.append((time_function(tf), v))
        x = assembler.x
        self.q, self.v, self.qdd, self.a = x.duplicate(), x.duplicate(), x.duplicate(), x.duplicate()
        self.r, self.dq, self.tmp, self.inc = x.duplicate(), x.duplicate(), x.duplicate(), x.duplicate()
        self.ksp = PETSc.KSP().create(comm=assembler.comm)
        self.ksp.setOperators(assembler.J)
        self.ksp.setFromOptions()
        self.am, self.af, self.gamma, self.beta = alpha_parameters(settings["rho_inf"])

    def _external(self, t):
        """assembler.force_ref := Σ φ_k(t) F_k (the assembler's residual uses it with λ = 1)."""
        self.asm.force_ref.zeroEntries()
        for phi, v in self.groups:
            self.asm.force_ref.axpy(phi(t), v)

    def _residual(self, q, qdd, t, r):
        """r = M q̈ + F_int(q) - F(t) on free rows, s (q - q̄) on held ones."""
        self._external(t)
        self.asm.residual(q, r, 1.0)
        self.M.multAdd(qdd, r, r)
        return r.norm()

    def _scale(self, qdd):
        self.M.mult(qdd, self.tmp)
        return self.tmp.norm() + self.asm.force_scale(1.0)

    def initialize(self):
        self.asm.X0.copy(self.q)
        self.v.zeroEntries()
        # M q̈0 = F(0) - F_int(q0): the residual with q̈ = 0 is -(M q̈0)
        self.qdd.zeroEntries()
        self._residual(self.q, self.qdd, 0.0, self.r)
        M = self.M.copy()
        lo = self.asm.owned[0]
        rows = (self.asm.con_local + lo).astype(PETSc.IntType)
        M.zeroRows(rows, diag=1.0)          # held coordinates: q̈ = 0
        ra = self.r.getArray()
        ra[self.asm.con_local] = 0.0
        del ra
        self.r.scale(-1.0)
        ksp = PETSc.KSP().create(comm=self.asm.comm)
        ksp.setOperators(M)
        ksp.setFromOptions()
        ksp.solve(self.r, self.qdd)
        self.qdd.copy(self.a)
        ksp.destroy()

    def step(self, t, h):
        """Advance from t to t + h; returns iterations or raises DynamicFailure (state kept)."""
        am, af, gamma, beta = self.am, self.af, self.gamma, self.beta
        q, v, qdd, a = self.q, self.v, self.qdd, self.a
        q1, v1, qdd1, a1 = q.copy(), v.copy(), q.duplicate(), a.duplicate()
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
        bp = (1.0 - am) / (h * h * beta * (1.0 - af))
        gp = gamma / (h * beta)
        tn = t + h
        dq_norm = math.inf
        for it in range(self.s["max_iterations"] + 1):
            rnorm = self._residual(q1, qdd1, tn, self.r)
            if not math.isfinite(rnorm):
                raise DynamicFailure("non-finite residual")
            # converged: force residual small against the forces in play, or (at the
            # round-off floor of stiff problems) the last correction small against the
            # step's displacement increment
            self.inc.waxpy(-1.0, q, q1)
            if (rnorm <= self.s["tolerance"] * self._scale(qdd1)
                    or dq_norm <= self.s["tolerance"] * self.inc.norm()
                    or dq_norm <= 1e-13 * q1.norm()):          # corrections at the coordinates' round-off
                break
            if it == self.s["max_iterations"]:
                raise DynamicFailure(f"no convergence in {it} iterations (residual {rnorm:.3e})")
            self.asm.jacobian(q1, self.asm.J, 1.0)
            self.asm.J.axpy(bp, self.M, PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
            self.ksp.setOperators(self.asm.J)
            self.r.scale(-1.0)
            self.ksp.solve(self.r, self.dq)
            if self.ksp.getConvergedReason() < 0:
                raise DynamicFailure("linear solve failed")
            dq_norm = self.dq.norm()
            q1.axpy(1.0, self.dq)
            v1.axpy(gp, self.dq)
            qdd1.axpy(bp, self.dq)
        a1.axpy((1.0 - af) / (1.0 - am), qdd1)
        self.asm.commit(q1)
        q1.copy(q)
        v1.copy(v)
        qdd1.copy(qdd)
        a1.copy(a)
        return it

    def kinetic_energy(self):
        self.M.mult(self.v, self.tmp)
        return 0.5 * self.tmp.dot(self.v)


def run_dynamic(analysis, assembler, on_step, log=print):
    """Integrate to t_end; on_step(Step, integrator) after each converged step."""
    ga = GeneralizedAlpha(assembler, analysis, log=log)
    ga.initialize()
    t, h, dt = 0.0, analysis["dt"], analysis["dt"]
    k, total, cutbacks = 0, 0, 0
    t_end = analysis["t_end"]
    while t < t_end - 1e-12 * dt:
        h = min(h, t_end - t)
        try:
            its = ga.step(t, h)
        except DynamicFailure as err:
            cutbacks += 1
            if cutbacks > analysis["max_cutbacks"]:
                raise DynamicFailure(f"step {k + 1} at t = {t:.6g} failed after {cutbacks - 1} cut-backs: {err}") \
                    from None
            h /= 2.0
            log(f"step {k + 1} at t = {t:.6g}: {err}; halving the time step to {h:.4g}")
            continue
        cutbacks = 0
        t += h
        k += 1
        total += its
        on_step(Step(k, t, its), ga)
        h = min(2.0 * h, dt)
    return k, total
