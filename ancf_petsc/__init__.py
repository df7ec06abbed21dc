"""ancf_petsc: ANCF Kirchhoff-Love thin shells with layered plasticity, on PETSc."""
from typing import Any

__version__ = "0.1.0"

def __getattr__(name: str) -> Any:
    # the Python API (api.py), imported on first use: `import ancf_petsc` stays light
    if name in ("Scene", "run", "Results"):
        from . import api
        return getattr(api, name)
    raise AttributeError(f"module 'ancf_petsc' has no attribute {name!r}")
