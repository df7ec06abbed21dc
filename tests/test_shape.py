"""Shape functions of the 36-coordinate ANCF plate (refs/ancf_plate_shape_functions.md)."""
import numpy as np
import pytest

from ancf_petsc.elements import shape
from ancf_petsc.geometry.mesh import build_shell_mesh
from ancf_petsc.geometry.patches import make_patch


def factored(xi, eta, a, b):
    """The sympy-factored [0,1]^2 forms of the reference file, transcribed."""
    return np.array([
        -(xi - 1) * (eta - 1) * (2 * eta**2 - eta + 2 * xi**2 - xi - 1),
        -a * xi * (xi - 1) ** 2 * (eta - 1),
        -b * eta * (eta - 1) ** 2 * (xi - 1),
        xi * (eta - 1) * (2 * eta**2 - eta + 2 * xi**2 - 3 * xi),
        -a * xi**2 * (xi - 1) * (eta - 1),
        b * xi * eta * (eta - 1) ** 2,
        -xi * eta * (2 * eta**2 - 3 * eta + 2 * xi**2 - 3 * xi + 1),
        a * xi**2 * eta * (xi - 1),
        b * xi * eta**2 * (eta - 1),
        eta * (xi - 1) * (2 * eta**2 - 3 * eta + 2 * xi**2 - xi),
        a * xi * eta * (xi - 1) ** 2,
        -b * eta**2 * (eta - 1) * (xi - 1),
    ])


def test_matches_reference_forms():
    rng = np.random.default_rng(1)
    a, b = 0.7, 1.9
    for xi, eta in rng.random((20, 2)):
        S = shape.evaluate(xi, eta)[0] * shape.slope_scales(a, b)
        # exact polynomials: agreement to round-off
        assert np.allclose(S, factored(xi, eta, a, b), atol=1e-13)


def test_nodal_interpolation_and_partition_of_unity():
    for k, (xi, eta) in enumerate(shape.NODES):
        T = shape.evaluate(xi, eta)
        for d, slot in ((0, 0), (1, 1), (2, 2)):        # value, ∂ξ, ∂η pick out r, r_ξ, r_η of node k
            expect = np.zeros(12)
            expect[3 * k + slot] = 1.0
            assert np.allclose(T[d], expect, atol=1e-13)
    for xi, eta in np.random.default_rng(2).random((10, 2)):
        T = shape.evaluate(xi, eta)
        assert abs(T[0][[0, 3, 6, 9]].sum() - 1.0) < 1e-13
        # derivatives of the position functions sum to zero (rigid translation)
        assert np.allclose(T[1:, [0, 3, 6, 9]].sum(axis=1), 0.0, atol=1e-12)


def test_second_derivatives_by_differences():
    h = 1e-5
    xi, eta = 0.31, 0.62
    T = shape.evaluate(xi, eta)
    d_xi = (shape.evaluate(xi + h, eta)[1] - shape.evaluate(xi - h, eta)[1]) / (2 * h)
    d_eta = (shape.evaluate(xi, eta + h)[2] - shape.evaluate(xi, eta - h)[2]) / (2 * h)
    d_mix = (shape.evaluate(xi, eta + h)[1] - shape.evaluate(xi, eta - h)[1]) / (2 * h)
    # central differences of cubic-in-one-variable polynomials: error O(h^2) ~ 1e-10
    assert np.allclose(T[3], d_xi, atol=1e-8)
    assert np.allclose(T[5], d_eta, atol=1e-8)
    assert np.allclose(T[4], d_mix, atol=1e-8)


PATCHES = [
    ({"surface": "rectangle", "lengths": [2.0, 1.0], "origin": [1.0, 2.0, 3.0]}, (3, 2)),
    ({"surface": "cylinder", "radius": 2.0, "length": 3.0, "angles": [0.0, 90.0]}, (8, 3)),
    ({"surface": "sphere", "radius": 1.5, "polar": [30.0, 100.0], "azimuth": [0.0, 80.0]}, (8, 8)),
    ({"surface": "annulus", "inner_radius": 1.0, "outer_radius": 2.0, "angles": [0.0, 180.0]}, (3, 12)),
]


@pytest.mark.parametrize("body,div", PATCHES, ids=[p[0]["surface"] for p in PATCHES])
def test_geometry_reproduction(body, div):
    """Interpolated mid-surface against the exact patch at element interiors.

    Rectangles are reproduced exactly (bilinear geometry in the span); curved patches
    by the cubic Hermite interpolation, whose error at these element sizes (<= 12 deg
    arcs) is below 1e-4 of the radius (Hermite error ~ (θ_e)^4 R / 384)."""
    patch = make_patch(body, "b")
    mesh = build_shell_mesh("b", patch, div)
    a, b = mesh.element_size
    sc = shape.slope_scales(a, b)
    nu = div[0]
    worst = 0.0
    for e, nodes in enumerate(mesh.elements):
        i, j = e % nu, e // nu
        X = mesh.X0[nodes].reshape(12, 3)
        for xi, eta in ((0.5, 0.5), (0.2, 0.7), (0.9, 0.1)):
            r = (shape.evaluate(xi, eta)[0] * sc) @ X
            u = patch.u_range[0] + (i + xi) * a
            v = patch.v_range[0] + (j + eta) * b
            r_exact = patch.evaluate(np.array(u), np.array(v))[0]
            worst = max(worst, np.linalg.norm(r - r_exact))
    scale = body.get("radius", body.get("outer_radius", 1.0))
    tol = 1e-12 if body["surface"] == "rectangle" else 1e-4 * scale
    assert worst < tol
