"""PETSc options: scene defaults under the command line (SCENES.md).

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
from petsc4py import PETSc

from .sequential_lu import SEQUENTIAL_LU_UNKNOWNS


class SolverOptionError(ValueError):
    """A PETSc option or solver setting that the solver refuses (bad input: exit 2)."""


# a direct factorisation through MUMPS on any number of ranks (DESIGN.md §4): LDLᵀ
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
SEQUENTIAL_LU = "ancf_petsc.solvers.sequential_lu.SequentialLU"
SNES_DEFAULTS = {
    "snes_linesearch_type": "basic",
    # a large first residual of a big load step is normal; cut-back handles real divergence
    "snes_divergence_tolerance": "unlimited",
}


def reason_name_of(reasons, code):
    """The name of a PETSc converged-reason code (reasons: e.g. PETSc.SNES.ConvergedReason)."""
    for name, value in vars(reasons).items():
        if value == code and not name.startswith("_"):
            return name
    return str(code)


def _text(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    return str(v)


class OptionsScope:
    """Inserts options where the database has none, and removes exactly those at exit.
    Scopes nest: the runner's (scene table, solver defaults) holds the solvers' own."""

    def __init__(self):
        self.inserted = []
        self.replaced = {}             # name: the value it had before override()

    def insert(self, values):
        """Insert {name: value} unless the database already has the name."""
        opts = PETSc.Options()
        for name, value in values.items():
            if value is not None and not opts.hasName(name):
                opts.setValue(name, _text(value))
                self.inserted.append(name)
        return self

    def override(self, values):
        """Set {name: value} as the command line would (None: a flag), whatever the
        database has; the previous values come back at exit."""
        opts = PETSc.Options()
        for name, value in values.items():
            if opts.hasName(name):
                self.replaced.setdefault(name, opts.getString(name))
            else:
                self.inserted.append(name)
            opts.setValue(name, "" if value is None else _text(value))
        return self

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        opts = PETSc.Options()
        for name in reversed(self.inserted):
            opts.delValue(name)
        for name, value in self.replaced.items():
            opts.setValue(name, value)
        self.inserted.clear()
        self.replaced.clear()
        return False


def scene_options(scene, scope):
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


def linear_solver_defaults(scope, symmetric, unknowns=None, ranks=1, saddle=True):
    """preonly with LDLᵀ (symmetric: the problem's matrices are, assembly.Assembler.symmetric)
    or LU, by MUMPS where the preconditioner in force is a factorisation, except a small
    symmetric system without multipliers (saddle False) on one rank: PETSc's own Cholesky
    (SMALL_SEQUENTIAL_UNKNOWNS).  Any -ksp_* / -pc_* option given overrides."""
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
        if opts.getString("pc_factor_mat_solver_type", "") == "petsc":
            scope.insert({"pc_factor_mat_ordering_type": "rcm"})
    return scope
