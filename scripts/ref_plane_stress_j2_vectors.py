"""The J2 test vectors of tests/test_j2_material.py, computed independently of the code's
plane-stress return map: a three-dimensional radial return with the thickness strain ε33
found by Newton so that σ33 = 0.

    .venv/bin/python scripts/ref_plane_stress_j2_vectors.py     # writes tests/data/refs/plane_stress_j2_testvectors_computed.csv

Each row is one step from the virgin state (E = 3000, ν = 0.3, σ_Y = 24.3, linear isotropic
hardening H = 300) to the in-plane strain [ε11, ε22, γ12] (engineering shear), ε13 = ε23 = 0.
For a trial ε33 the 3-D return is closed form (linear hardening: Δε̄ᵖ = f_trial / (3G + H),
s = s_trial (1 - 3G Δε̄ᵖ / q_trial)); σ33(ε33) is smooth and increasing, and Newton with a
central-difference slope drives it to |σ33| < 1e-13 σ_Y.  The columns: the strain, σ11, σ22,
σ12, ε̄ᵖ and the plane-stress multiplier Δγ of εᵖ = Δγ P σ (Simo–Taylor's), which equals
(3/2) Δε̄ᵖ / σ_eq for a step from the virgin state."""
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TABLE = ROOT / "tests" / "data" / "refs" / "plane_stress_j2_testvectors_computed.csv"
E, NU, SY, H = 3000.0, 0.3, 24.3, 300.0
STRAINS = [(0.02, 0.0, 0.0), (0.01, -0.005, 0.02), (0.03, 0.03, 0.0), (0.0, 0.0, 0.05)]
G, KB = E / (2 * (1 + NU)), E / (3 * (1 - 2 * NU))


def return_3d(eps: np.ndarray) -> tuple[np.ndarray, float]:
    """Stress (3x3) and Δε̄ᵖ of the 3-D radial return from the virgin state at strain eps (3x3)."""
    vol = np.trace(eps)
    dev = eps - vol / 3 * np.eye(3)
    s_trial = 2 * G * dev
    q_trial = np.sqrt(1.5 * np.sum(s_trial * s_trial))
    f = q_trial - SY
    if f <= 0:
        return s_trial + KB * vol * np.eye(3), 0.0
    dep = f / (3 * G + H)
    s = s_trial * (1 - 3 * G * dep / q_trial)
    return s + KB * vol * np.eye(3), dep


def plane_stress_point(e11: float, e22: float, g12: float) -> tuple[np.ndarray, float, float]:
    """(σ11, σ22, σ12), ε̄ᵖ, Δγ with ε33 such that σ33 = 0."""
    def sigma33(e33: float) -> float:
        eps = np.array([[e11, g12 / 2, 0.0], [g12 / 2, e22, 0.0], [0.0, 0.0, e33]])
        return return_3d(eps)[0][2, 2]
    e33 = -NU / (1 - NU) * (e11 + e22)              # the elastic guess
    for _ in range(100):
        r = sigma33(e33)
        if abs(r) < 1e-13 * SY:
            break
        h = 1e-7 * max(abs(e33), 1e-3)
        e33 -= r / ((sigma33(e33 + h) - sigma33(e33 - h)) / (2 * h))
    else:
        raise RuntimeError(f"σ33 = 0 not reached for {e11, e22, g12}")
    eps = np.array([[e11, g12 / 2, 0.0], [g12 / 2, e22, 0.0], [0.0, 0.0, e33]])
    sig, dep = return_3d(eps)
    stress = np.array([sig[0, 0], sig[1, 1], sig[0, 1]])
    q = np.sqrt(stress[0] ** 2 + stress[1] ** 2 - stress[0] * stress[1] + 3 * stress[2] ** 2)
    return stress, dep, 1.5 * dep / q if dep > 0 else 0.0


def main() -> None:
    rows = []
    for e in STRAINS:
        s, ep, dg = plane_stress_point(*e)
        rows.append(f"{e[0]:g},{e[1]:g},{e[2]:g},{s[0]:.12g},{s[1]:.12g},{s[2]:.12g},{ep:.12g},{dg:.12g}")
    TABLE.write_text(
        "# source: this project, scripts/ref_plane_stress_j2_vectors.py: a 3-D radial return with sigma33 = 0 "
        "by Newton on eps33 (not the code's plane-stress closed form); one step from the virgin state, E=3000 "
        "nu=0.3 sigmaY=24.3 H=300 (linear isotropic); strain Voigt [e11,e22,2e12]\n"
        "eps11,eps22,gamma12,sig11,sig22,sig12,epbar,dgamma\n" + "\n".join(rows) + "\n")
    print(f"wrote {TABLE} ({len(rows)} rows)")


if __name__ == "__main__":
    main()
