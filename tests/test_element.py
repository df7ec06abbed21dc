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
