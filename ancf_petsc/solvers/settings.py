"""The solvers' settings: frozen dataclasses that io/scene.py builds once from the
validated `[analysis]` table (docs/scenes_contract.md; the README's key table gives the meaning of
each).  The defaults here are the scene's; a test or a script may build them directly
(`ArcLengthSettings(tolerance=1e-10, arc_length=0.1)`) and derive variants with
`dataclasses.replace`."""
from dataclasses import dataclass, field
from typing import Any, Optional, Protocol

__all__ = ["ArcLengthSettings", "DynamicSettings", "NewtonSettings", "StaticSettings"]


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
    type: str = "static"
    steps: int = 10                     # equal load-factor increments to 1
    newton: str = "full"                           # "modified" (keep the factored matrix, solvers/reuse.py) | "full"
    max_contraction: float = 0.25       # modified Newton: rebuild when |r_k|/|r_k-1| exceeds it
    tolerance: float = 1e-6             # Newton: residual relative to the step's first
    max_iterations: int = 25
    min_increment: float = 1e-5
    max_cutbacks: int = 12
    predictor: str = "secant"           # "secant" | "none"


@dataclass(frozen=True)
class ArcLengthSettings:
    type: str = "arclength"
    newton: str = "full"                           # "modified" (keep the factored matrix, solvers/reuse.py) | "full"
    max_contraction: float = 0.25       # modified Newton: rebuild when |r_k|/|r_k-1| exceeds it
    tolerance: float = 1e-6             # residual against the forces in equilibrium
    max_iterations: int = 20
    max_cutbacks: int = 10
    max_steps: int = 500
    desired_iterations: int = 5         # the arc length adapts towards this many iterations
    driver: str = "crisfield"           # "crisfield" (ours) | "petsc" (SNESNEWTONAL)
    reuse_factorization: bool = True
    stop: dict[str, Any] = field(default_factory=lambda: {"probe": "load_factor", "above": 1.0})
    arc_length: Optional[float] = None          # exactly one of arc_length and initial_load_factor
    initial_load_factor: Optional[float] = None
    max_arc_length: Optional[float] = None
    control: Optional[str] = None               # a displacement probe: displacement control
    retrace: str = "switch"             # the stop probe turning back while the load falls: "switch"
                                        # (reject, go on by displacement control of it) | "stop" | "allow"
    retrace_tolerance: float = 1e-3     # how far back (of its furthest progress) counts as turning back
    max_plastic_increment: Optional[float] = None   # accuracy: largest effective plastic strain increment
    max_dissipation_share: Optional[float] = None   # accuracy: largest plastic work of an increment
                                                    # as a share of the external work done (None: off)
    predictor_tangent: str = "last"     # the predictor's tangent: "last" (factored at the last increment's
                                        # last iterate) | "converged" (a new one at the converged state)


@dataclass(frozen=True)
class DynamicSettings:
    type: str = "dynamic"
    dt: float = 1e-3
    t_end: float = 1.0
    rho_inf: float = 0.8
    integrator: str = "generalized-alpha"       # "generalized-alpha" | "alpha2"
    newton: str = "modified"            # "modified" (keep the factored matrix, solvers/reuse.py) | "full"
    max_contraction: float = 0.25       # modified Newton: rebuild when |r_k|/|r_k-1| exceeds it
    tolerance: float = 1e-6
    max_iterations: int = 20
    max_cutbacks: int = 8
    predictor: str = "acceleration"             # "acceleration" | "velocity" | "none"
