"""PETSc options: scene defaults under the command line (SCENES.md).

Order of precedence: command line > scene [petsc] table > our defaults.  The command
line is already in the options database when PETSc is initialised, so a scene or
default value is only inserted where the database has no entry.
"""
from petsc4py import PETSc


class SolverOptionError(ValueError):
    """A PETSc option or solver setting that the solver refuses (bad input: exit 2)."""


# direct LU through MUMPS on any number of ranks (DESIGN.md §4)
LINEAR_DEFAULTS = {"ksp_type": "preonly", "pc_type": "lu"}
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


def insert_defaults(values):
    """Insert {name: value} unless the database already has the name."""
    opts = PETSc.Options()
    for name, value in values.items():
        if value is not None and not opts.hasName(name):
            opts.setValue(name, _text(value))


def insert_solver_defaults(snes=True):
    """Our defaults (SNES ones only for solvers that use SNES: PETSc reports options that
    nothing read); MUMPS only where the preconditioner in force is a factorisation."""
    insert_defaults(LINEAR_DEFAULTS)
    if snes:
        insert_defaults(SNES_DEFAULTS)
    if PETSc.Options().getString("pc_type", "") in ("lu", "cholesky"):
        insert_defaults({"pc_factor_mat_solver_type": "mumps"})
