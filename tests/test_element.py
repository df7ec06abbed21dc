"""Element kernels: invariance, energy consistency and the analytic Jacobian."""
import numpy as np
import pytest

from helpers import (assembled_force, assembled_tangent, central_difference_jacobian, rigidly_moved, rotation,
                     serial_block, shell_scene)

BODIES = {
    "flat": {"surface": "rectangle", "lengths": [2.0, 1.0], "divisions": [2, 2]},
    "cylinder": {"surface": "cylinder", "radius": 1.0, "length": 1.0, "angles": [0.0, 90.0], "divisions": [3, 2]},
    "sphere": {"surface": "sphere", "radius": 1.0, "polar": [40.0, 100.0], "azimuth": [10.0, 80.0],
               "divisions": [2, 2]},
}


@pytest.mark.parametrize("name", BODIES)
def test_rigid_motion_gives_zero_force(name):
    model, lb = serial_block(shell_scene(BODIES[name]))
    q = rigidly_moved(model.X0, rotation([0.3, -1.0, 0.5], 2.1), np.array([0.4, -1.2, 3.0]))
    F = assembled_force(lb, q, model.ndofs)
    # a typical internal force of this model for a unit-order strain is E h ~ 50; in a
    # rigid motion strains are round-off (~1e-15), so forces must be at round-off too
    assert np.abs(lb.eps).max() < 1e-12
    assert np.abs(F).max() < 1e-10


def deformed_state(model, amplitude, seed):
    rng = np.random.default_rng(seed)
    q = rigidly_moved(model.X0, rotation([1.0, 0.2, 0.1], 0.7), np.zeros(3))
    return q + amplitude * rng.standard_normal(q.size)


@pytest.mark.parametrize("name", BODIES)
def test_force_is_gradient_of_strain_energy(name):
    model, lb = serial_block(shell_scene(BODIES[name]))
    q = deformed_state(model, 0.05, 3)
    F = assembled_force(lb, q, model.ndofs)
    d = np.random.default_rng(4).standard_normal(q.size)
    h = 1e-6
    dU = (lb.strain_energy(q + h * d) - lb.strain_energy(q - h * d)) / (2 * h)
    # central difference error O(h^2 U''') ~ 1e-10 relative
    assert abs(dU - F @ d) < 1e-7 * abs(F @ d)


@pytest.mark.parametrize("name", BODIES)
def test_analytic_jacobian_against_central_differences(name):
    model, lb = serial_block(shell_scene(BODIES[name]))
    q = deformed_state(model, 0.05, 5)
    K = assembled_tangent(lb, q, model.ndofs)
    Kfd = central_difference_jacobian(lambda x: assembled_force(lb, x, model.ndofs), q, 1e-6)
    # central differences: truncation ~h^2 and round-off ~eps|F|/h ~ 1e-10 relative to |K|
    assert np.abs(K - Kfd).max() < 1e-6 * np.abs(K).max()
    assert np.abs(K - K.T).max() < 1e-12 * np.abs(K).max()


@pytest.mark.parametrize("name", ["flat", "cylinder"])
def test_consistent_mass_and_gravity(name):
    """1ᵀM1 over the position coordinates is the body's mass (partition of unity); the
    mass matrix is symmetric positive definite; gravity sums to m g."""
    from ancf_petsc.elements.mass import mass_and_weight
    model, lb = serial_block(shell_scene(BODIES[name]))
    b = model.blocks[0]
    rho_h = 7.0 * 0.05
    m, w = mass_and_weight(model.X0, b.dofs, b.scale, rho_h)
    area = 2.0 * 1.0 if name == "flat" else 1.0 * np.pi / 2 * 1.0
    pos = np.array([1.0, 0, 0] * 4)                       # unit translation: r = 1, slopes 0
    total = np.einsum("t,ets,s->", pos, m, pos)
    # flat: exact (4x4 Gauss); cylinder: the area of the interpolated surface, whose
    # cubic Hermite arcs of 30 degrees are short of the circle by ~θ⁴/720 ≈ 1e-4
    tol = 1e-13 if name == "flat" else 3e-4
    assert abs(total / (rho_h * area) - 1) < tol
    assert abs(np.einsum("t,et->", pos, w) / (rho_h * area) - 1) < tol
    assert np.allclose(m, m.transpose(0, 2, 1)) and np.all(np.linalg.eigvalsh(m) > 0)


def test_residual_without_moduli_changes_neither_tangent_nor_commit():
    """A modified Newton's residuals skip the layered section's moduli (assembly/local.py):
    a tangent requested afterwards at the same q must be the one a fresh evaluation gives,
    a state quantity or commit after it must reuse its trial history.  Exact equality:
    the same kernels on the same input, only the caching differs."""
    j2 = {"m": {"model": "j2", "E": 1000.0, "nu": 0.3, "yield_stress": 0.5, "hardening": 100.0}}
    scene = shell_scene({**BODIES["cylinder"], "thickness_points": 5}, material=j2)
    model, lean = serial_block(scene)
    _, full = serial_block(scene)
    q = deformed_state(model, 0.05, 7)
    lean.evaluate(q, tangent=False, want_moduli=False)
    full.evaluate(q, tangent=False)
    assert (lean.section.trial[..., 3] > 0).any()             # the state has yielded
    assert np.array_equal(lean.Fe, full.Fe)
    Fe = lean.Fe.copy()
    lean.evaluate(q, tangent=True)                          # recomputes, now with moduli
    full.evaluate(q, tangent=True)                          # reuses the residual's moduli
    assert np.array_equal(lean.Ke, full.Ke) and np.array_equal(lean.Fe, Fe)
    q2 = deformed_state(model, 0.05, 8)
    lean.evaluate(q2, tangent=False, want_moduli=False)
    full.evaluate(q2, tangent=False)
    lean.commit(q2)
    full.commit(q2)
    assert np.array_equal(lean.section.committed, full.section.committed)
    assert lean.work_plastic == full.work_plastic > 0
