"""Linear elastic plane-stress moduli (St. Venant-Kirchhoff, Li et al. Eq. 33)."""
import numpy as np
from ..arrays import FloatArray

__all__ = ["plane_stress_matrix"]


def plane_stress_matrix(E: float, nu: float) -> FloatArray:
    """C in Voigt notation [11, 22, 12] with engineering shear strain."""
    return E / (1.0 - nu * nu) * np.array([[1.0, nu, 0.0], [nu, 1.0, 0.0], [0.0, 0.0, 0.5 * (1.0 - nu)]])
