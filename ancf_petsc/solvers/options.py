"""PETSc options: scene defaults under the command line (docs/scenes_contract.md).

Order of precedence: command line > scene [petsc] table > the solver's defaults.  The
command line is already in the options database when PETSc is initialised, so a scene
or default value is only inserted where the database has no entry, and only for the
duration of the run (an OptionsScope removes what it inserted: a second run in the same
process, a test or a parameter study, starts from the command line again).

Prefixes: the PETSc objects' own scheme, no prefix of ours: -snes_* (static Newton,
SNESNEWTONAL, TSALPHA2's Newton), -ksp_* / -pc_* (every linear solve: SNES's, the arc
length's bordered solves, the saddle-point system of generalized-α), -ts_* (TSALPHA2).
Each solver's defaults live with it: LINEAR_DEFAULTS and SNES_DEFAULTS here for all,
static.newton_defaults, alpha2.Alpha2.defaults and newtonal's step size in their modules.
"""
import re
from typing import Any, Callable, Literal, Mapping, Optional

from petsc4py import PETSc

from .sequential_lu import SEQUENTIAL_LU_UNKNOWNS

__all__ = ["ITERATIVE_DEFAULTS", "LINEAR_DEFAULTS", "NONNEGATIVE", "OptionsScope", "PETSC_NUMBER_WORDS", "SEQUENTIAL_LU",
           "SMALL_SEQUENTIAL_UNKNOWNS", "SNES_DEFAULTS", "SolverOptionError", "TYPE_OPTIONS",
           "UNIT_INTERVAL", "VIEWER_OPTION", "check_database", "linear_solver_defaults", "linear_solver_given",
           "scene_options",
           "viewer_spec_problem"]


class SolverOptionError(ValueError):
    """A PETSc option or solver setting that the solver refuses (bad input: exit 2)."""


# a direct factorisation through MUMPS on any number of ranks: LDLᵀ
# (-pc_type cholesky, MUMPS' symmetric indefinite factorisation) where the matrices are
# symmetric, LU elsewhere (bench/stepping.md: LDLᵀ 37 % cheaper per factorisation on the
# §5.2 octant, 1 and 2 ranks)
LINEAR_DEFAULTS = {"ksp_type": "preonly"}
# below this many unknowns on one rank PETSc's own sparse Cholesky (reverse Cuthill-McKee
# ordering) is faster than MUMPS, whose fixed cost per factorisation dominates there
# (bench/stepping.md, small systems on one rank: Sze §3.1's 306 unknowns 0.15 against 0.58
# ms per factorisation and its solves, a 225-unknown plate 0.38 against 0.75, 441: even,
# 729: 3.7 against 2.3 ms).  It does not pivot: only for symmetric statics, whose held coordinates
# keep a scaled unit diagonal.  Dynamics' saddle points (a zero block of multipliers) take an
# LU of their own up to SEQUENTIAL_LU_UNKNOWNS (sequential_lu.py: the multipliers eliminated
# after their coordinates) and MUMPS' pivoting LU above.
SMALL_SEQUENTIAL_UNKNOWNS = 400
# dynamics' iterative solver (analysis.linear_solver = "iterative"; solvers/saddle.py eliminates
# the multipliers): block Jacobi with incomplete Cholesky blocks (PETSc's ICC keeps its pivots
# positive by a Manteuffel shift: CG needs a positive definite preconditioner, and ILU(0) broke
# down at 200 x 200), ILU(0) for GMRES; a relative tolerance well under Newton's (1e-6) so that
# the iterates are those of the direct solver to ~1e-9 (tests/test_iterative_dynamics.py).  On the
# 50 x 50 §5.4 plate (measured): ICC and ILU(0) 26.5 CG iterations a solve, GAMG with the
# rigid-body near null space 38 at 4 x the time, SOR 47, point Jacobi 160
ITERATIVE_DEFAULTS = {"pc_type": "bjacobi", "ksp_rtol": 1e-8}
SEQUENTIAL_LU = "ancf_petsc.solvers.sequential_lu.SequentialLU"
SNES_DEFAULTS = {
    "snes_linesearch_type": "basic",
    # a large first residual of a big load step is normal; cut-back handles real divergence
    "snes_divergence_tolerance": "unlimited",
}


def _text(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return str(v)


class OptionsScope:
    """Inserts options where the database has none, and removes exactly those at exit.
    Scopes nest: the runner's (scene table, solver defaults) holds the solvers' own."""

    def __init__(self) -> None:
        self.inserted: list[str] = []
        self.replaced: dict[str, str] = {}     # name: the value it had before override()

    def insert(self, values: Mapping[str, object]) -> "OptionsScope":
        """Insert {name: value} unless the database already has the name."""
        opts = PETSc.Options()
        for name, value in values.items():
            if value is not None and not opts.hasName(name):
                opts.setValue(name, _text(value))
                self.inserted.append(name)
        return self

    def override(self, values: Mapping[str, object]) -> "OptionsScope":
        """Set {name: value} as the command line would (None: a flag), whatever the
        database has; the previous values come back at exit."""
        opts = PETSc.Options()
        for name, value in values.items():
            if opts.hasName(name):
                self.replaced.setdefault(name, str(opts.getString(name)))
            else:
                self.inserted.append(name)
            opts.setValue(name, "" if value is None else _text(value))
        return self

    def __enter__(self) -> "OptionsScope":
        return self

    def __exit__(self, *exc: object) -> Literal[False]:
        opts = PETSc.Options()
        for name in reversed(self.inserted):
            opts.delValue(name)
        for name, value in self.replaced.items():
            opts.setValue(name, value)
        self.inserted.clear()
        self.replaced.clear()
        return False


def linear_solver_given() -> bool:
    """Whether the command line or the scene's [petsc] table chose the linear solver."""
    opts = PETSc.Options()
    return any(opts.hasName(name) for name in ("ksp_type", "pc_type"))


def scene_options(scene: Mapping[str, Any], scope: OptionsScope) -> OptionsScope:
    """The scene's [petsc] table, then our defaults for its analysis, into `scope` (SNES
    options only for the analyses that use SNES: PETSc reports options that nothing read).
    The linear solver's defaults follow once the problem is known (linear_solver_defaults)."""
    from .static import newton_defaults
    analysis = scene["analysis"]
    scope.insert(scene["petsc"])
    if analysis.type == "static":
        scope.insert(newton_defaults(analysis))
    if analysis.type == "static" or (analysis.type == "dynamic" and analysis.integrator == "alpha2"):
        scope.insert(SNES_DEFAULTS)
    return scope


def linear_solver_defaults(scope: OptionsScope, symmetric: bool, unknowns: Optional[int] = None, ranks: int = 1,
                           saddle: bool = True, iterative: bool = False, out_of_core: bool = False) -> OptionsScope:
    """preonly with LDLᵀ (symmetric: the problem's matrices are, assembly.Assembler.symmetric)
    or LU, by MUMPS where the preconditioner in force is a factorisation, except a small
    symmetric system without multipliers (saddle False) on one rank: PETSc's own Cholesky
    (SMALL_SEQUENTIAL_UNKNOWNS).  out_of_core: MUMPS' factors on disk (ICNTL(22) = 1).
    iterative: ITERATIVE_DEFAULTS instead (CG where symmetric, else GMRES).  Any -ksp_* /
    -pc_* / -mat_mumps_* option given overrides."""
    if iterative:
        scope.insert({"ksp_type": "cg" if symmetric else "gmres", **ITERATIVE_DEFAULTS})
        if PETSc.Options().getString("pc_type", "") == "bjacobi":
            scope.insert({"sub_pc_type": "icc" if symmetric else "ilu"})
        return scope
    scope.insert(LINEAR_DEFAULTS)
    opts = PETSc.Options()
    if saddle and unknowns is not None and unknowns <= SEQUENTIAL_LU_UNKNOWNS:
        # dynamics' small saddle points: PETSc's LU of the whole matrix on every rank, the
        # multipliers after their coordinates (solvers/sequential_lu.py); -pc_type lu is MUMPS again
        scope.insert({"pc_type": "python"})
        if opts.getString("pc_type", "") == "python":
            return scope.insert({"pc_python_type": SEQUENTIAL_LU})
    scope.insert({"pc_type": "cholesky" if symmetric else "lu"})
    pc_type = opts.getString("pc_type", "")
    if pc_type in ("lu", "cholesky"):
        small = (pc_type == "cholesky" and symmetric and not saddle and ranks == 1
                 and unknowns is not None and unknowns <= SMALL_SEQUENTIAL_UNKNOWNS)
        scope.insert({"pc_factor_mat_solver_type": "petsc" if small else "mumps"})
        if out_of_core:
            scope.insert({"mat_mumps_icntl_22": 1})
        if opts.getString("pc_factor_mat_solver_type", "") == "petsc":
            scope.insert({"pc_factor_mat_ordering_type": "rcm"})
    return scope


# the type options of the objects our solvers create, and how to ask PETSc whether a
# value is registered: set it on a throwaway object of that class (PETSc's own registry,
# so aliases and registered plugins pass)
def _try_type(make: Callable[[], Any], value: str) -> bool:
    obj = make()
    try:
        obj.setType(value)
        return True
    except PETSc.Error:
        return False
    finally:
        obj.destroy()


def _linesearch(value: str) -> bool:
    snes = PETSc.SNES().create(comm=PETSc.COMM_SELF)
    try:
        snes.getLineSearch().setType(value)
        return True
    except PETSc.Error:
        return False
    finally:
        snes.destroy()


def _solver_package(value: str) -> bool:
    known = {v for k, v in vars(PETSc.Mat.SolverType).items() if not k.startswith("_")}
    return value == "petsc" or (value in known and bool(PETSc.Sys.hasExternalPackage(value)))


TYPE_OPTIONS: dict[str, Callable[[str], bool]] = {
    "snes_type": lambda v: _try_type(lambda: PETSc.SNES().create(comm=PETSc.COMM_SELF), v),
    "ksp_type": lambda v: _try_type(lambda: PETSc.KSP().create(comm=PETSc.COMM_SELF), v),
    "pc_type": lambda v: _try_type(lambda: PETSc.PC().create(comm=PETSc.COMM_SELF), v),
    "ts_type": lambda v: _try_type(lambda: PETSc.TS().create(comm=PETSc.COMM_SELF), v),
    "snes_linesearch_type": _linesearch,
    "pc_factor_mat_solver_type": _solver_package,
    "pc_factor_mat_ordering_type": lambda v: v in {x for k, x in vars(PETSc.Mat.OrderingType).items()
                                                   if not k.startswith("_")},
}
# numeric options our solvers read and the values PETSc accepts for them (a NaN tolerance
# makes every convergence test false: PETSc's error 63 deep in the first solve)
NONNEGATIVE = ("snes_rtol", "snes_atol", "snes_stol", "ksp_rtol", "ksp_atol", "ksp_divtol", "ts_dt", "ts_max_time",
               "snes_max_it", "snes_max_funcs", "ksp_max_it", "ts_max_steps", "ts_max_snes_failures",
               "ts_max_reject", "snes_linesearch_damping")
UNIT_INTERVAL = ("ts_alpha_radius",)
# what PETSc reads in place of a number (PetscOptionsReal/Int)
PETSC_NUMBER_WORDS = ("default", "petsc_default", "decide", "petsc_decide", "determine", "petsc_determine",
                      "unlimited", "petsc_unlimited")


# options whose value is a viewer, "[TYPE][:FILE[:FORMAT]]" (PetscOptionsCreateViewer):
# "-snes_monitor stdout" or "-ksp_view nosuch" failed only when the solver first used them
VIEWER_OPTION = re.compile(r"(.+_(monitor(_short|_true_residual)?|converged_reason|view)|log_view)")


def viewer_spec_problem(text: str) -> Optional[str]:
    """None when text is a viewer specification PETSc reads, else what is wrong with it."""
    if not text:
        return None
    parts = text.split(":")
    types = {v for k, v in vars(PETSc.Viewer.Type).items() if not k.startswith("_")}
    if parts[0] and parts[0] not in types:
        return f"not a viewer: '[TYPE][:FILE[:FORMAT]]' with TYPE one of {', '.join(sorted(types))}"
    formats = {k.lower() for k in vars(PETSc.Viewer.Format) if not k.startswith("_")}
    if len(parts) > 2 and parts[2] and parts[2] not in formats:
        return f"{parts[2]!r} is not a viewer format (e.g. ascii_info, ascii_info_detail, default)"
    return None


def check_database(scene_table: Optional[Mapping[str, Any]] = None, file: str = "scene") -> None:
    """Every option in the database (command line and the scene's [petsc] table) that names
    a type of one of our solvers' objects must be a registered type, and every value that
    reads as a number must be finite (those in NONNEGATIVE >= 0, UNIT_INTERVAL in [0, 1]).
    SolverOptionError names the option (as the scene's `petsc.NAME` where the value is the
    scene table's), before anything is created or written."""
    values = PETSc.Options().getAll()
    scene_table = scene_table or {}
    for name, value in sorted(values.items()):
        text = "" if value is None else str(value).strip()      # None: a flag given no value
        source = (f"{file}: petsc.{name} = {text!r}" if name in scene_table and _text(scene_table[name]) == text
                  else f"-{name} {text}")
        if VIEWER_OPTION.fullmatch(name):
            problem = viewer_spec_problem(text)
            if problem:
                raise SolverOptionError(f"{source}: {problem}")
            continue
        check = TYPE_OPTIONS.get(name)
        if check is not None and not check(text):
            raise SolverOptionError(f"{source}: not a {name[:-5].replace('_', ' ')} type this PETSc build knows "
                                    f"(PETSc {'.'.join(map(str, PETSc.Sys.getVersion()))}; -help lists them)")
        try:
            number = float(text)
        except ValueError:
            if name in NONNEGATIVE + UNIT_INTERVAL and text.lower() not in PETSC_NUMBER_WORDS:
                raise SolverOptionError(f"{source}: must be a number") from None
            continue
        if number != number or number in (float("inf"), float("-inf")):
            raise SolverOptionError(f"{source}: must be a finite number")
        if name in NONNEGATIVE and number < 0 and not (name.endswith(("_max_it", "_max_funcs", "_max_steps"))
                                                       and number == -1):
            raise SolverOptionError(f"{source}: must be >= 0")
        if name in UNIT_INTERVAL and not 0.0 <= number <= 1.0:
            raise SolverOptionError(f"{source}: must lie in [0, 1]")
