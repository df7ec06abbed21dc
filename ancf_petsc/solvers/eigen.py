"""Natural frequencies and linearized buckling loads on SLEPc (docs/theory/eigen.md).

Modal analysis: K φ = ω² M φ about the reference state (K the tangent there, M the constant
consistent mass), by Krylov–Schur with shift-and-invert: (K - σM)⁻¹ M φ = θ φ,
θ = 1/(ω² - σ), the K - σM factored once by MUMPS (Cholesky, LDLᵀ, where K is symmetric;
LU otherwise).  By default σ is a small negative shift, -1e-10 of ω²_ref, the mean ratio of
K's and M's diagonals (about the highest element frequency squared): K - σM is then regular
even for a free-floating structure (its rigid motions have ω² = 0: θ = 1/|σ|, found first),
the modes come in ascending ω², and a supported structure's lowest θ are unaffected (a
16 x 16 plate's ω₁² is 5e-6 ω²_ref, a 96 x 96 one's about 4e-9).  A rigid motion's computed
ω² is round-off, ε_mach ω²_ref times a small factor (1e-16 to 1e-15 ω²_ref measured on free
plates): a mode below 1e-2 |σ| = 1e-12 ω²_ref is a zero mode.  With target_hz, σ is
(2π f)² and the modes nearest it are found.  Symmetric problems are GHEP (Lanczos-like,
B-orthogonal modes, M semi-definite with purification), others GNHEP.

Linearized buckling: (K₀ + λ K_σ) φ = 0 (K_σ assembly/eigen.py's stress stiffness of the
scene's loads), solved as (-K_σ) φ = μ K₀ φ, μ = 1/λ: the largest real μ are the lowest
positive load factors; the
operator K₀⁻¹(-K_σ) needs one factorisation of K₀ (the structure must be supported:
runner's mechanism check).  GHEP where K₀ is symmetric (and positive definite), else GNHEP.

Modes are scaled so that their largest position component is 1 (Abaqus' "displacement"
normalisation); generalized mass m = φᵀMφ, participation Γ_k = φᵀM t_k / m along the rigid
translations t_k, effective mass Γ_k² m.  Every -eps_* and -st_* option of SLEPc overrides
the defaults (the plain prefixes: one eigenproblem per analysis).
"""
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Optional, Protocol

import numpy as np
from petsc4py import PETSc

from .records import AnalysisFailure, Observer, StepRecord

if TYPE_CHECKING:          # (SLEPc is loaded by the eigen analyses only: a run of another kind need not)
    from slepc4py import SLEPc
from .reuse import Work
from .settings import ModalSettings

__all__ = ["BucklingSolver", "EigenFailure", "EigenOperators", "ModalSolver", "ZERO_MODE_OF_SHIFT"]

# the default shift, of the mean ratio diag(K)/diag(M) (module docstring)
SHIFT_OF_DIAGONAL_RATIO = 1e-10
# a mode with |ω²| below this share of |σ| is a zero (rigid-body) mode (module docstring)
ZERO_MODE_OF_SHIFT = 1e-2


class EigenFailure(AnalysisFailure):
    """SLEPc converged fewer eigenpairs than asked for, or its factorisation failed."""


class EigenOperators(Protocol):
    """What the eigensolvers use of a model (assembly/eigen.EigenOperators implements it)."""
    symmetric: bool
    size: float                # the model's size (its bounding box's diagonal)
    m: int                     # joint equations (multipliers in the saddle point)

    def stiffness(self, x: PETSc.Vec, load_factor: float = 0.0, /) -> PETSc.Mat: ...
    def mass(self) -> PETSc.Mat: ...
    def linear_response(self, x: PETSc.Vec, /) -> PETSc.Vec: ...
    def stress_stiffness(self, x: PETSc.Vec, u: PETSc.Vec, load_factor: float = 0.0, /) -> PETSc.Mat: ...
    def vector(self) -> PETSc.Vec: ...
    def translation(self, axis: int, /) -> PETSc.Vec: ...
    def position_max(self, phi: PETSc.Vec, /) -> float: ...
    def coordinates(self, phi: PETSc.Vec, /) -> np.ndarray: ...
    def drawn_state(self, phi: PETSc.Vec, amplitude: float, base: Optional[PETSc.Vec] = None, /) -> PETSc.Vec: ...


# the drawn modes' largest displacement, of the model's size (fields.h5: a visible shape)
DRAWN_AMPLITUDE = 0.1


@dataclass
class EigenReport:
    """What an eigen analysis found (run.json "eigen" and modes.csv / buckling.csv)."""
    rows: list[dict[str, float]] = field(default_factory=list)
    vectors: list[np.ndarray] = field(default_factory=list)     # each mode's owned coordinates (modes.h5)
    iterations: int = 0
    converged: int = 0
    problem_type: str = ""
    solver: str = ""
    target: float = 0.0


def _diagonal_ratio(K: PETSc.Mat, M: PETSc.Mat) -> float:
    """mean |diag K| / mean |diag M| over the rows where M's diagonal is nonzero."""
    dk, dm = K.getDiagonal().getArray(readonly=True), M.getDiagonal().getArray(readonly=True)
    rows = dm != 0.0
    mpi = K.getComm().tompi4py()
    sk, sm = mpi.allreduce(float(np.abs(dk[rows]).sum())), mpi.allreduce(float(np.abs(dm[rows]).sum()))
    return sk / sm if sm > 0 else 1.0


def _eps(A: PETSc.Mat, B: PETSc.Mat, hermitian: bool, nev: int, tolerance: float, max_iterations: int,
         which: str, target: Optional[float], invert: bool, comm: Any) -> "SLEPc.EPS":
    """A Krylov–Schur EPS on (A, B), its spectral transformation factored by MUMPS; the
    -eps_* / -st_* options override these defaults; which: the name of an EPS.Which."""
    from slepc4py import SLEPc
    eps = SLEPc.EPS().create(comm=comm)
    eps.setOperators(A, B)
    eps.setProblemType(SLEPc.EPS.ProblemType.GHEP if hermitian else SLEPc.EPS.ProblemType.GNHEP)
    eps.setType(SLEPc.EPS.Type.KRYLOVSCHUR)
    eps.setDimensions(nev)
    eps.setTolerances(tolerance, max_iterations)
    st = eps.getST()
    if invert:
        st.setType(SLEPc.ST.Type.SINVERT)
    if target is not None:
        eps.setTarget(target)
    eps.setWhichEigenpairs(getattr(SLEPc.EPS.Which, which))
    ksp = st.getKSP()
    ksp.setType(PETSc.KSP.Type.PREONLY)
    pc = ksp.getPC()
    pc.setType(PETSc.PC.Type.CHOLESKY if hermitian else PETSc.PC.Type.LU)
    pc.setFactorSolverType("mumps")
    eps.setFromOptions()
    return eps


def _solver_name(eps: "SLEPc.EPS", problem_type: bool = True) -> str:
    """What solves, as the -eps_* / -st_* options left it: 'krylovschur + sinvert (GHEP)'."""
    name = f"{eps.getType()} + {eps.getST().getType()}"
    return f"{name} ({'GHEP' if eps.isHermitian() else 'GNHEP'})" if problem_type else name


def _solve(eps: "SLEPc.EPS", matrix: str, likely: str) -> None:
    """eps.solve(); its failure an EigenFailure that says what failed (a factorisation of a
    singular matrix: what makes it so, likely)."""
    try:
        eps.solve()
    except (PETSc.Error, SystemError) as err:
        cause = err if isinstance(err, PETSc.Error) else (err.__cause__ or err.__context__ or err)
        lines = [line.strip() for line in str(cause).splitlines() if line.strip()]
        detail = lines[-1] if lines else repr(cause)        # (PETSc's message: its last line)
        factorisation = any(word in detail for word in ("MUMPS", "pivot", "Factor", "INFOG"))
        raise EigenFailure(f"SLEPc's solve failed ({detail})" + (f": the factorisation of {matrix}, singular: {likely}"
                                                                   if factorisation else
                                                                   ": see the PETSc error above; -eps_type, -st_type "
                                                                   "and -eps_* options may not suit each other")) from err


class _EigenSolver:
    """The common run of both analyses: solve, normalise, report each mode to the observer."""
    name = ""

    def __init__(self, operators: EigenOperators, settings: Any, log: Callable[..., None], work: Work,
                 x0: PETSc.Vec) -> None:
        self.ops, self.s, self.log, self.work = operators, settings, log, work
        self.x0 = x0
        self.report = EigenReport()

    def solve_pencil(self) -> tuple["SLEPc.EPS", PETSc.Mat]:
        """The EPS, solved, and the matrix its modes are normalised against (M or K₀)."""
        raise NotImplementedError

    def eigenvalue(self, theta: float) -> float:
        """The analysis' eigenvalue (ω² or λ) of SLEPc's."""
        raise NotImplementedError

    def row(self, value: float, phi: PETSc.Vec, B: PETSc.Mat, error: float) -> dict[str, float]:
        raise NotImplementedError

    def run(self, observer: Observer, resume: Any = None, /) -> tuple[int, int, bool]:
        eps, B = self.solve_pencil()
        self.work.factorizations += 1          # (one of K - σM, or of K₀; and K₀ u = F for buckling)
        nconv = eps.getConverged()
        its = eps.getIterationNumber()
        self.report.iterations, self.report.converged = its, nconv
        self.report.problem_type = "GHEP" if eps.isHermitian() else "GNHEP"
        self.report.solver = _solver_name(eps, problem_type=False)
        if nconv < self.s.modes:
            raise EigenFailure(f"{self.name}: SLEPc converged {nconv} of the {self.s.modes} eigenpairs asked for "
                               f"in {its} restarts (raise analysis.max_iterations, or -eps_ncv)")
        found = []
        vr, vi = eps.getOperators()[0].createVecs()
        for i in range(nconv):
            theta = eps.getEigenpair(i, vr, vi)
            error = float(eps.computeError(i, eps.ErrorType.RELATIVE))
            found.append((self.eigenvalue(float(np.real(theta))), error, vr.copy()))
        found = self.order(found)[:self.s.modes]
        stopped = False
        for k, (value, error, phi) in enumerate(found, start=1):
            scale = self.ops.position_max(phi)
            phi.scale(1.0 / scale if scale > 0 else 1.0)
            row = self.row(value, phi, B, error)
            self.report.rows.append(row)
            self.report.vectors.append(self.ops.coordinates(phi))
            state = self.ops.drawn_state(phi, DRAWN_AMPLITUDE * self.ops.size, self.x0)
            # (the solve's restarts counted once, with the first mode)
            record = StepRecord(step=k, time=row[self.time_column], load_factor=row.get("load_factor", 0.0),
                                iterations=its if k == 1 else 0, state=state)
            stopped = observer(record)
            if stopped:
                break
        eps.destroy()
        return len(self.report.rows), its, stopped

    time_column = ""

    def order(self, found: list[Any]) -> list[Any]:
        return found


class ModalSolver(_EigenSolver):
    name = "modal analysis"
    time_column = "frequency_hz"

    def __init__(self, operators: EigenOperators, settings: ModalSettings, log: Callable[..., None], work: Work,
                 x0: PETSc.Vec) -> None:
        super().__init__(operators, settings, log, work, x0)
        self.shift = 0.0
        self.translations = [operators.translation(k) for k in range(3)]     # (the participations' t_x, t_y, t_z)

    def solve_pencil(self) -> tuple["SLEPc.EPS", PETSc.Mat]:
        K = self.ops.stiffness(self.x0)
        M = self.ops.mass()
        # (a model of rigid bodies only has no stiffness: every mode is a zero mode, any shift does)
        ratio = _diagonal_ratio(K, M) or 1.0 / SHIFT_OF_DIAGONAL_RATIO
        target_hz = self.s.target_hz
        self.shift = (2 * math.pi * target_hz) ** 2 if target_hz is not None else -SHIFT_OF_DIAGONAL_RATIO * ratio
        self.report.target = self.shift
        eps = _eps(K, M, self.ops.symmetric, self.s.modes, self.s.tolerance, self.s.max_iterations,
                   "TARGET_MAGNITUDE", self.shift, True, K.getComm())
        self.log(f"modal analysis: {self.s.modes} modes, shift {self.shift:.4g} (rad/s)^2, {_solver_name(eps)}")
        _solve(eps, "K - sigma M", "a motion that neither the stiffness nor the mass resists (a massless "
                                   "coordinate left free?)")
        return eps, M

    def eigenvalue(self, theta: float) -> float:
        return theta           # (SLEPc returns the pencil's eigenvalue, ω², not θ)

    def order(self, found: list[Any]) -> list[Any]:
        # nearest the shift first (ascending ω² for the default negative shift)
        return sorted(found, key=lambda f: abs(f[0] - self.shift))

    def row(self, value: float, phi: PETSc.Vec, B: PETSc.Mat, error: float) -> dict[str, float]:
        Mphi = B.createVecLeft()
        B.mult(phi, Mphi)
        mass = float(np.real(phi.dot(Mphi)))
        zero = self.s.target_hz is None and abs(value) < ZERO_MODE_OF_SHIFT * abs(self.shift)
        omega = 0.0 if zero else math.copysign(math.sqrt(abs(value)), value)
        row = {"eigenvalue": value, "omega": omega, "frequency_hz": omega / (2 * math.pi),
               "generalized_mass": mass}
        for t, axis in zip(self.translations, "xyz"):
            gamma = float(np.real(t.dot(Mphi))) / mass if mass > 0 else 0.0
            row[f"participation_{axis}"] = gamma
        for axis in "xyz":
            row[f"effective_mass_{axis}"] = row[f"participation_{axis}"] ** 2 * mass
        row["zero_mode"] = 1.0 if zero else 0.0
        row["relative_error"] = error
        return row


class BucklingSolver(_EigenSolver):
    name = "buckling analysis"
    time_column = "load_factor"

    def solve_pencil(self) -> tuple["SLEPc.EPS", PETSc.Mat]:
        K0 = self.ops.stiffness(self.x0)
        u = self.ops.linear_response(self.x0)
        try:
            Ks = self.ops.stress_stiffness(self.x0, u)
        except ValueError as err:       # (the loads' linear response is zero: every load's value 0)
            raise EigenFailure(f"{self.name}: {err} (the loads' values are all zero?)") from None
        Ks.scale(-1.0)
        hermitian = self.ops.symmetric and self.ops.m == 0
        eps = _eps(Ks, K0, hermitian, self.s.modes, self.s.tolerance, self.s.max_iterations,
                   "LARGEST_REAL", None, False, K0.getComm())
        self.log(f"buckling analysis: {self.s.modes} modes, the pencil (-K_sigma, K_0), {_solver_name(eps)}")
        _solve(eps, "K_0", "the supports leave a mechanism, or the loaded state is past a limit point")
        return eps, K0

    def eigenvalue(self, theta: float) -> float:
        return 1.0 / theta if theta != 0.0 else math.inf

    def order(self, found: list[Any]) -> list[Any]:
        # the lowest positive load factors first, then the negative ones (load reversed)
        return sorted(found, key=lambda f: (f[0] <= 0, abs(f[0])))

    def row(self, value: float, phi: PETSc.Vec, B: PETSc.Mat, error: float) -> dict[str, float]:
        return {"load_factor": value, "relative_error": error}
