"""Plane-stress J2 return mapping at a material point against closed-form answers."""
import numpy as np
import pytest

from conftest import reference_table
from ancf_petsc.material import j2

E, NU, SY, K = 3000.0, 0.3, 24.3, 300.0
G = E / (2 * (1 + NU))
EB = E / (1 - NU)          # equibiaxial modulus


def ret(eps, hist=None, K=K, method="exact"):
    s, C, h = np.zeros(3), np.zeros((3, 3)), np.zeros(7)
    f = j2.return_map_exact if method == "exact" else j2.return_map_gerstmayr
    f(np.asarray(eps, float), np.zeros(7) if hist is None else hist, E, NU, SY, K, s, C, h)
    return s, C, h


def test_computed_test_vectors():
    for row in reference_table("plane_stress_j2_testvectors_computed.csv"):
        s, _, h = ret(row[:3])
        # the file prints 12 significant digits
        assert np.allclose(s, row[3:6], rtol=1e-10, atol=1e-9)
        assert np.isclose(h[3], row[6], rtol=1e-10)


@pytest.mark.parametrize("K_", [K, 0.0], ids=["hardening", "perfect"])
def test_equibiaxial_closed_form(K_):
    e = 0.03
    s, _, h = ret([e, e, 0.0], K=K_)
    # s = E/(1-ν)(e - ε̄ᵖ/2) and s = σY + K ε̄ᵖ
    ep = (EB * e - SY) / (K_ + EB / 2)
    assert np.isclose(h[3], ep, rtol=1e-12)
    assert np.allclose(s[:2], SY + K_ * ep, rtol=1e-12) and abs(s[2]) < 1e-12
    assert np.allclose(h[:2], ep / 2, rtol=1e-12)          # ε^p = Δγ P σ: each ε̄ᵖ/2


@pytest.mark.parametrize("K_", [K, 0.0], ids=["hardening", "perfect"])
def test_pure_shear_closed_form(K_):
    gamma = 0.05
    s, _, h = ret([0.0, 0.0, gamma], K=K_)
    ep = (np.sqrt(3) * G * gamma - SY) / (3 * G + K_)      # τ = G(γ - √3 ε̄ᵖ), √3 τ = σY + K ε̄ᵖ
    assert np.isclose(h[3], ep, rtol=1e-12)
    assert np.isclose(s[2], (SY + K_ * ep) / np.sqrt(3), rtol=1e-12)
    assert np.allclose(s[:2], 0.0, atol=1e-12)


def uniaxial(e11, hist=None, K_=K):
    """Drive ε11, find ε22 with σ22 = 0 by Newton on the consistent tangent."""
    e22 = -NU * e11
    for _ in range(30):
        s, C, h = ret([e11, e22, 0.0], hist, K=K_)
        if abs(s[1]) < 1e-12 * SY:
            break
        e22 -= s[1] / C[1, 1]
    return s, C, h, e22


@pytest.mark.parametrize("K_", [K, 0.0], ids=["hardening", "perfect"])
def test_uniaxial_stress_closed_form(K_):
    e = 0.05
    s, C, h, _ = uniaxial(e, K_=K_)
    # 1-D: σ = σY + E K/(E + K)(ε - σY/E); ε̄ᵖ = ε - σ/E
    sig = SY + E * K_ / (E + K_) * (e - SY / E)
    assert np.isclose(s[0], sig, rtol=1e-10)
    assert np.isclose(h[3], e - sig / E, rtol=1e-9)
    # the tangent restricted to σ22 = 0 is the 1-D elasto-plastic modulus E K/(E + K)
    Et = C[0, 0] - C[0, 1] * C[1, 0] / C[1, 1]
    assert np.isclose(Et, E * K_ / (E + K_), rtol=1e-8, atol=1e-8)


def test_elastic_unloading_after_yield():
    s1, _, h1 = ret([0.03, 0.03, 0.0])
    d = np.array([-0.001, -0.0005, 0.0004])
    s2, C2, h2 = ret(np.array([0.03, 0.03, 0.0]) + d, h1)
    Ce = E / (1 - NU**2) * np.array([[1, NU, 0], [NU, 1, 0], [0, 0, (1 - NU) / 2]])
    assert np.allclose(s2, s1 + Ce @ d, rtol=1e-12)
    assert np.array_equal(h2[:4], h1[:4]) and np.allclose(C2, Ce)


def test_equibiaxial_load_reversal():
    e1, e2 = 0.03, -0.03
    s1, _, h1 = ret([e1, e1, 0.0])
    ep1 = h1[3]
    s2, _, h2 = ret([e2, e2, 0.0], h1)
    # isotropic hardening: reverse yield at s = -(σY + K ε̄ᵖ1), then compressive flow
    ep = (EB * ep1 - EB * e2 - SY) / (EB / 2 + K)
    assert EB * (e2 - ep1 / 2) < -(SY + K * ep1)            # the reversal does reach yield
    assert np.isclose(h2[3], ep, rtol=1e-12)
    assert np.allclose(s2[:2], -(SY + K * ep), rtol=1e-12)


def test_equibiaxial_path_in_steps_equals_one_step():
    """Backward Euler is exact where the stress direction cannot turn (equibiaxial by
    symmetry) with linear hardening: 16 steps give the one-step answer."""
    h = np.zeros(7)
    for e in np.linspace(0.0, 0.04, 17)[1:]:
        s, _, h = ret([e, e, 0.0], h)
    s1, _, h1 = ret([0.04, 0.04, 0.0])
    assert np.allclose(s, s1, rtol=1e-9) and np.isclose(h[3], h1[3], rtol=1e-9)


def fd_tangent(eps, hist, method, h=1e-7):
    C = np.zeros((3, 3))
    for j in range(3):
        ep, em = np.array(eps, float), np.array(eps, float)
        ep[j] += h
        em[j] -= h
        C[:, j] = (ret(ep, hist, method=method)[0] - ret(em, hist, method=method)[0]) / (2 * h)
    return C


@pytest.mark.parametrize("method", ["exact", "gerstmayr"])
@pytest.mark.parametrize("eps", [[0.02, 0.0, 0.0], [0.01, -0.005, 0.02], [0.0, 0.0, 0.05], [0.031, 0.029, 0.001]])
def test_consistent_tangent_against_differences(method, eps):
    # from a plastic, non-virgin state, and from the virgin state
    _, _, hist = ret([0.012, 0.004, 0.006], method=method)
    for hst in (None, hist):
        s, C, _ = ret(eps, hst, method=method)
        Cfd = fd_tangent(eps, hst, method)
        # central differences of a smooth map: ~1e-9 relative; 1e-6 asked
        assert np.abs(C - Cfd).max() < 1e-6 * np.abs(C).max()


def test_gerstmayr_is_exact_for_perfect_plasticity_on_a_radial_path():
    """Flow direction frozen at σ_n and radius frozen at t_n cost nothing when neither
    changes: perfect plasticity, continuing an equibiaxial path."""
    _, _, h = ret([0.02, 0.02, 0.0], K=0.0)
    se, _, he = ret([0.03, 0.03, 0.0], h, K=0.0)
    sg, _, hg = ret([0.03, 0.03, 0.0], h, K=0.0, method="gerstmayr")
    assert np.allclose(se, sg, rtol=1e-12) and np.isclose(he[3], hg[3], rtol=1e-12)
    # with hardening it lags (radius frozen): stress stays on the old yield surface
    _, _, h = ret([0.02, 0.02, 0.0])
    sg, _, _ = ret([0.03, 0.03, 0.0], h, method="gerstmayr")
    assert np.isclose(sg[0], SY + K * h[3], rtol=1e-12)


def test_newton_on_the_multiplier_converges_for_huge_steps():
    """The safeguarded iteration does not diverge: a strain of 1000 times yield."""
    s, C, h = ret([8.1, -3.0, 5.0], K=0.0)
    assert np.all(np.isfinite(s)) and np.all(np.isfinite(C))
    Ps = np.array([(2 * s[0] - s[1]) / 3, (2 * s[1] - s[0]) / 3, 2 * s[2]])
    assert np.isclose(0.5 * s @ Ps, SY**2 / 3, rtol=1e-10)        # on the yield surface


def test_the_test_vectors_are_what_their_generator_computes():
    """scripts/ref_plane_stress_j2_vectors.py (a 3-D radial return with σ33 = 0 found by
    Newton on ε33, independent of j2.py's closed form) reproduces the committed table to its
    12 printed digits: the table can be regenerated, and it is not the code's own output."""
    import importlib.util
    from conftest import ROOT
    spec = importlib.util.spec_from_file_location("ref_j2", ROOT / "scripts" / "ref_plane_stress_j2_vectors.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    table = reference_table("plane_stress_j2_testvectors_computed.csv")
    assert len(table) == len(gen.STRAINS)
    for row, strain in zip(table, gen.STRAINS):
        stress, epbar, dgamma = gen.plane_stress_point(*strain)
        assert np.allclose(row[:3], strain, rtol=0, atol=0)
        assert np.allclose(row[3:8], [*stress, epbar, dgamma], rtol=1e-11, atol=1e-12), (row, stress, epbar, dgamma)
