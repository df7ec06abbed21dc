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
