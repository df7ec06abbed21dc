"""ancf_petsc: ANCF Kirchhoff-Love thin shells with layered plasticity, on PETSc."""
__version__ = "0.1.0"
