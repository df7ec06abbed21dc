"""The solvers' settings: frozen dataclasses that io/scene.py builds once from the
validated `[analysis]` table (docs/scenes_contract.md).

Each field is one key of the table, declared once here with its default, what it means and
what values it takes (`key(...)`: bounds, choices, required): the scene reader validates
every key from these declarations (io/scene._validate_analysis), so the keys, their defaults
and their checks cannot drift apart.  A test or a script may build settings directly
(`ArcLengthSettings(tolerance=1e-10, arc_length=0.1)`) and derive variants with
`dataclasses.replace`."""
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, Callable, Optional, Protocol

__all__ = ["ArcLengthSettings", "BucklingSettings", "DynamicSettings", "ModalSettings", "NewtonSettings",
           "StaticSettings", "KeySpec", "key",
           "key_specs"]


@dataclass(frozen=True)
class KeySpec:
    """What a key of [analysis] means and takes (the field's metadata; io/scene.py checks
    values by it)."""
    doc: str
    kind: str = "number"                 # "number" | "string" | "bool" | "table" (checked by the reader)
    lo: Optional[float] = None
    hi: Optional[float] = None
    lo_open: bool = False
    hi_open: bool = False
    integer: bool = False
    choices: Optional[tuple[str, ...]] = None
    required: bool = False               # no default: the scene must give it


def key(default: Any, doc: str, *, factory: Optional[Callable[[], Any]] = None, **spec: Any) -> Any:
    """A settings field: its default (None: absent unless given) and its KeySpec."""
    meta = {"key": KeySpec(doc, **spec)}
    if factory is not None:
        return field(default_factory=factory, metadata=meta)
    return field(default=default, metadata=meta)


def key_specs(settings: type) -> list[tuple[str, Any, KeySpec]]:
    """(name, default, spec) of each key of a settings class, in declaration order."""
    return [(f.name, f.default_factory() if f.default_factory is not MISSING else f.default, f.metadata["key"])
            for f in fields(settings)]


NEWTON_POLICIES = ("modified", "full")
_NEWTON = ("\"modified\": keep the factored iteration matrix while the iteration contracts (solvers/reuse.py); "
           "\"full\": a new one at every iteration")
_CONTRACTION = "modified Newton: rebuild the matrix when |r_k| / |r_k-1| exceeds it"
_ITERATIONS = "Newton iterations of a step before it counts as failed"
_CUTBACKS = "consecutive halvings of a failed step before the run stops"


class NewtonSettings(Protocol):
    """What every analysis' settings say of its Newton iteration (solvers/reuse.py)."""
    @property
    def newton(self) -> str: ...
    @property
    def max_contraction(self) -> float: ...
    @property
    def max_iterations(self) -> int: ...
    @property
    def tolerance(self) -> float: ...
    @property
    def max_cutbacks(self) -> int: ...


@dataclass(frozen=True)
class StaticSettings:
    type: str = key("static", "the analysis", kind="string", choices=("static",))
    steps: int = key(10, "equal load-factor increments from 0 to 1", lo=1, integer=True)
    newton: str = key("full", _NEWTON, kind="string", choices=NEWTON_POLICIES)
    max_contraction: float = key(0.25, _CONTRACTION, lo=0.0, hi=1.0, lo_open=True)
    tolerance: float = key(1e-6, "Newton: the residual relative to the step's first", lo=0.0, hi=1.0, lo_open=True)
    max_iterations: int = key(25, _ITERATIONS, lo=1, integer=True)
    min_increment: float = key(1e-5, "the smallest load-factor increment a cut-back may reach", lo=0.0, hi=1.0,
                               lo_open=True)
    max_cutbacks: int = key(12, _CUTBACKS, lo=0, integer=True)
    predictor: str = key("secant", "the start of a step: \"secant\" (extrapolate the last increment) | \"none\"",
                         kind="string", choices=("secant", "none"))


@dataclass(frozen=True)
class ArcLengthSettings:
    type: str = key("arclength", "the analysis", kind="string", choices=("arclength",))
    newton: str = key("full", _NEWTON, kind="string", choices=NEWTON_POLICIES)
    max_contraction: float = key(0.25, _CONTRACTION, lo=0.0, hi=1.0, lo_open=True)
    tolerance: float = key(1e-6, "the residual against the forces in equilibrium", lo=0.0, hi=1.0, lo_open=True)
    max_iterations: int = key(20, _ITERATIONS, lo=1, integer=True)
    max_cutbacks: int = key(10, _CUTBACKS, lo=0, integer=True)
    max_steps: int = key(500, "increments at most", lo=1, integer=True)
    desired_iterations: int = key(5, "the arc length adapts towards this many iterations an increment", lo=1,
                                  integer=True)
    driver: str = key("crisfield", "\"crisfield\" (ours) | \"petsc\" (SNESNEWTONAL)", kind="string",
                      choices=("crisfield", "petsc"))
    reuse_factorization: bool = key(True, "one factorisation for both right-hand sides of an iteration", kind="bool")
    stop: dict[str, Any] = key(None, "{probe = NAME, above = V} or {probe = NAME, below = V}: the end of the path",
                               factory=lambda: {"probe": "load_factor", "above": 1.0}, kind="table")
    step_control: str = key("auto", "\"auto\": the first increment, the largest and each next one from the path "
                                    "itself (the linear response to the stop, the iterations, the turn of the path); "
                                    "\"plain\": the paper's Crisfield method, the steps as given (arc_length or "
                                    "initial_load_factor required)", kind="string", choices=("auto", "plain"))
    max_turn: float = key(5.0, "degrees: the largest angle between an increment's predictor and its converged "
                                "chord (auto: retried shorter past it, sized to half of it; plain: reported)",
                          lo=0.0, hi=90.0, lo_open=True)
    arc_length: Optional[float] = key(None, "the first increment's arc length (at most one of arc_length and "
                                            "initial_load_factor; auto: neither needed)", lo=0.0, lo_open=True)
    initial_load_factor: Optional[float] = key(None, "the first increment's load factor, by the tangent "
                                                     "predictor (not 0)")
    max_arc_length: Optional[float] = key(None, "the arc length at most (auto: by default a fifth of the linear "
                                                "response's length to the stop)", lo=0.0, lo_open=True)
    control: Optional[str] = key(None, "a displacement probe: displacement control of it", kind="string")
    retrace: str = key("switch", "the stop probe turning back while the load falls: \"switch\" (reject, go on by "
                                 "displacement control of it) | \"stop\" | \"allow\"", kind="string",
                       choices=("switch", "stop", "allow"))
    retrace_tolerance: float = key(1e-3, "how far back (of its furthest progress) counts as turning back", lo=0.0,
                                   lo_open=True)
    max_plastic_increment: Optional[float] = key(None, "accuracy: the largest effective plastic strain increment "
                                                       "of an increment (0: off; default 0.3 of the yield strain)",
                                                 lo=0.0)
    max_dissipation_share: Optional[float] = key(None, "accuracy: the largest share of the work done that one "
                                                       "increment dissipates (0: off; default 5e-3)", lo=0.0, hi=1.0)
    predictor_tangent: str = key("last", "the predictor's tangent: \"last\" (factored at the last increment's last "
                                         "iterate) | \"converged\" (a new one at the converged state)",
                                 kind="string", choices=("last", "converged"))


DYNAMIC_PREDICTORS = ("acceleration", "constant", "extrapolate", "velocity", "none")


@dataclass(frozen=True)
class DynamicSettings:
    type: str = key("dynamic", "the analysis", kind="string", choices=("dynamic",))
    dt: float = key(1e-3, "the time step", lo=0.0, lo_open=True, required=True)
    t_end: float = key(1.0, "the end time", lo=0.0, lo_open=True, required=True)
    rho_inf: float = key(0.8, "generalized-α's spectral radius at infinite frequency", lo=0.0, hi=1.0)
    integrator: str = key("generalized-alpha", "\"generalized-alpha\" (ours) | \"alpha2\" (PETSc TSALPHA2)",
                          kind="string", choices=("generalized-alpha", "alpha2"))
    newton: str = key("modified", _NEWTON, kind="string", choices=NEWTON_POLICIES)
    max_contraction: float = key(0.25, _CONTRACTION, lo=0.0, hi=1.0, lo_open=True)
    tolerance: float = key(1e-6, "the residual against the forces in play", lo=0.0, hi=1.0, lo_open=True)
    max_iterations: int = key(20, _ITERATIONS, lo=1, integer=True)
    max_cutbacks: int = key(8, _CUTBACKS, lo=0, integer=True)
    predictor: str = key("acceleration", "Newton's start: " + " | ".join(f'"{p}"' for p in DYNAMIC_PREDICTORS)
                         + " (solvers/dynamic.GeneralizedAlpha.step)", kind="string", choices=DYNAMIC_PREDICTORS)
    adaptive: Optional[dict[str, float]] = key(None, "time steps chosen by the local error estimate { tolerance = e, "
                                                     "dt_min = a, dt_max = b } (dt: the first step; "
                                                     "solvers/step_control.py)", kind="table")
    linear_solver: str = key("auto", "the iteration matrix's solver: \"direct\" (MUMPS, or our LU of small "
                                     "systems); \"iterative\" (CG, or GMRES where the matrix is unsymmetric, with "
                                     "block Jacobi/ICC(0) (ILU(0) for GMRES), the joints' multipliers eliminated: "
                                     "solvers/saddle.py); "
                                     "\"auto\": direct where MUMPS' analysis says its factorisation fits the memory, "
                                     "else direct with the factors out of core (on disk) where that fits, else "
                                     "iterative (generalized-alpha; -ksp_*/-pc_*/-mat_mumps_icntl_22 options override)",
                             kind="string", choices=("auto", "direct", "iterative"))
    damping: Optional[dict[str, float]] = key(None, "Rayleigh damping { alpha = a, beta = b }: the force (a M + b K0) q̇, "
                                                    "K0 the tangent at the reference state (generalized-alpha only)",
                                              kind="table")


_EIGEN_TOLERANCE = "SLEPc's relative tolerance of each eigenpair (its residual |A x - λ B x| against |λ| |x|)"


@dataclass(frozen=True)
class ModalSettings:
    type: str = key("modal", "the analysis", kind="string", choices=("modal",))
    modes: int = key(10, "natural modes wanted: the lowest (or those nearest target_hz)", lo=1, integer=True)
    target_hz: Optional[float] = key(None, "the modes nearest this frequency instead of the lowest (Hz)", lo=0.0)
    tolerance: float = key(1e-8, _EIGEN_TOLERANCE, lo=0.0, hi=1.0, lo_open=True)
    max_iterations: int = key(1000, "SLEPc's restarts at most", lo=1, integer=True)


@dataclass(frozen=True)
class BucklingSettings:
    type: str = key("buckling", "the analysis", kind="string", choices=("buckling",))
    modes: int = key(4, "buckling modes wanted: the lowest positive load factors", lo=1, integer=True)
    tolerance: float = key(1e-8, _EIGEN_TOLERANCE, lo=0.0, hi=1.0, lo_open=True)
    max_iterations: int = key(1000, "SLEPc's restarts at most", lo=1, integer=True)
