"""Section models: generalised strains (ε_m, χ) per Gauss point -> resultants and moduli.

ElasticSection: closed-form resultants N = h C ε_m, M = h³/12 C χ (Li et al. Eq. 40); no
layers, no history, constant moduli (a broadcast view, no per-point storage).
LayeredSection: Gauss-Legendre layers through the thickness with the plane-stress J2
return map in each (Eq. 41), history per (element, gp, layer) kept as committed and
trial arrays: every evaluation starts from the committed state, `commit` is called
only on a converged step, so a cut-back needs no roll-back.
"""
from typing import Any, Mapping

import numpy as np

from ..arrays import FloatArray
from . import j2
from .elastic import plane_stress_matrix

__all__ = ["ElasticSection", "LayeredSection", "make_section"]


class ElasticSection:
    layered = False
    symmetric = True

    def __init__(self, material: Mapping[str, Any], thickness: float, shape: tuple[int, int]) -> None:
        C = plane_stress_matrix(material["E"], material["nu"])
        D6 = np.zeros((6, 6))
        D6[:3, :3] = thickness * C
        D6[3:, 3:] = thickness ** 3 / 12.0 * C
        self.moduli = np.broadcast_to(D6, shape + (6, 6))
        from ..elements.shell_kernels import elastic_section
        self._kernel = elastic_section

    def update(self, eps: FloatArray, stress: FloatArray, want_moduli: bool = True) -> None:
        self._kernel(eps, self.moduli, stress)

    def commit(self) -> None:
        pass

    def stored_energy(self, eps: FloatArray, stress: FloatArray, dA: FloatArray) -> float:
        return 0.5 * float(np.dot(np.einsum("egi,egi->eg", eps, stress).ravel(), dA.ravel()))

    def max_plastic_strain(self) -> float:
        return 0.0

    def plastic_work_increment(self, dA: FloatArray) -> float:
        return 0.0

    def max_plastic_strain_increment(self) -> float:
        return 0.0


class LayeredSection:
    layered = True

    def __init__(self, material: Mapping[str, Any], thickness: float, points: int, shape: tuple[int, int]) -> None:
        x, w = np.polynomial.legendre.leggauss(points)
        self.z = 0.5 * thickness * x
        self.wz = 0.5 * thickness * w
        self.E, self.nu = material["E"], material["nu"]
        if material["model"] == "j2":
            self.sy0, self.K = material["yield_stress"], material["hardening"]
            self.method = j2.GERSTMAYR if material["return_mapping"] == "gerstmayr" else j2.EXACT
        else:   # elastic material integrated by layers: a yield stress that is never reached
            self.sy0, self.K, self.method = np.inf, 0.0, j2.EXACT
        self.symmetric = self.method == j2.EXACT
        self.moduli = np.zeros(shape + (6, 6))
        self.committed = np.zeros(shape + (points, j2.HISTORY_SIZE))
        self.trial = np.zeros_like(self.committed)

    def update(self, eps: FloatArray, stress: FloatArray, want_moduli: bool = True) -> None:
        j2.layered_section(eps, self.committed, self.z, self.wz, self.E, self.nu, self.sy0, self.K, self.method,
                           stress, self.moduli, self.trial, want_moduli)

    def commit(self) -> None:
        self.committed[...] = self.trial

    def plastic_work_increment(self, dA: FloatArray) -> float:
        """Σ dA Σ_k w_k ½(σ_n + σ_{n+1})·(εᵖ_{n+1} - εᵖ_n) from the committed to the trial
        state (shear strains are engineering ones, so the Voigt dot product is the work):
        the trapezoidal plastic work, for which stored elastic energy plus plastic work
        equals the trapezoidal internal work ½(σ_n + σ_{n+1})·Δε of linear elasticity."""
        return j2.layered_plastic_work(self.committed, self.trial, self.wz, dA)

    def stored_energy(self, eps: FloatArray, stress: FloatArray, dA: FloatArray) -> float:
        return j2.layered_stored_energy(eps, self.trial, self.z, self.wz, dA, self.E, self.nu)

    def plastic_strain_layers(self) -> FloatArray:
        """Committed effective plastic strain per (element, layer): max over in-plane points."""
        return self.committed[..., 3].max(axis=1)

    def max_plastic_strain(self) -> float:
        return float(self.committed[..., 3].max()) if self.committed.size else 0.0

    def max_plastic_strain_increment(self) -> float:
        """Largest increase of the effective plastic strain from the committed to the trial
        state over the layer points."""
        return float((self.trial[..., 3] - self.committed[..., 3]).max()) if self.committed.size else 0.0


def make_section(material: Mapping[str, Any], thickness: float, thickness_points: int, shape: tuple[int, int],
                 dimension: int = 3) -> "ElasticSection | LayeredSection":
    if dimension == 2 and material["model"] == "j2":
        # in-plane membrane: the return map at the mid-surface only (one point, weight h);
        # its bending moduli Σwz, Σwz² vanish, as the plane problem needs
        return LayeredSection(material, thickness, 1, shape)
    if thickness_points == 0:
        return ElasticSection(material, thickness, shape)
    return LayeredSection(material, thickness, thickness_points, shape)
