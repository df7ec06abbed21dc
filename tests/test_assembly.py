"""The assembled PETSc residual and Jacobian (elements, edge moment, constraints)."""
import numpy as np
import pytest
import petsc4py

petsc4py.init([])
from petsc4py import PETSc  # noqa: E402

from conftest import RUNS  # noqa: E402
from helpers import residual_differences  # noqa: E402
from ancf_petsc.assembly.assembler import Assembler  # noqa: E402
from ancf_petsc.runner import prepare  # noqa: E402


def dense(J):
    return J.convert("dense").getDenseArray().copy()


def test_assembled_jacobian_with_edge_moment_against_differences():
    scene, model = prepare(RUNS / "sze_3_2_end_moment.toml", ["body.strip.divisions=[3,1]"])
    asm = Assembler(model, PETSc.COMM_SELF)
    lam = 0.4
    x = asm.X0.copy()
    rng = np.random.default_rng(7)
    x.setArray(x.getArray() + 0.05 * rng.standard_normal(x.getSize()))
    a = x.getArray()              # constrained coordinates at their values at this load factor
    a[asm.con_local] = asm.layout.con_ref + lam * asm.layout.con_disp
    del a
    asm.jacobian(x, asm.J, lam)
    K = dense(asm.J)
    Kfd = residual_differences(asm, x, lam, range(x.getSize()))
    # the element + edge-moment tangent (central differences agree to ~1e-9
    # relative) on the free columns; constrained rows are those of the identity, and
    # with nothing prescribed to move their columns are zero (the symmetric elimination:
    # the held coordinates' corrections are zero, assembler.py)
    con = model.constrained
    free = np.setdiff1d(np.arange(model.ndofs), con)
    assert asm.layout.symmetric_elimination
    assert np.abs(K[:, free] - Kfd[:, free]).max() < 1e-6 * np.abs(K).max()
    assert np.array_equal(K[con], asm.con_scale * np.eye(model.ndofs)[con])
    assert not K[np.ix_(free, con)].any()
    # the conservative edge moment and the elastic section: a symmetric matrix (to the
    # round-off of the element sums), so LDLᵀ is the default factorisation
    assert asm.symmetric and np.abs(K - K.T).max() < 1e-12 * np.abs(K).max()


def test_prescribed_displacement_keeps_the_held_columns():
    """A prescribed increment needs K_fc Δq̄ (the tangent predictor of the prescribed
    step): with a nonzero prescribed value the held columns stay, as in the residual's
    finite differences, and the matrix is not flagged symmetric (LU by default)."""
    scene, model = prepare(RUNS / "li2021_5_1_strip_plastic.toml", ["body.strip.divisions=[3,1]"])
    asm = Assembler(model, PETSc.COMM_SELF)
    assert np.any(model.prescribed) and not asm.layout.symmetric_elimination and not asm.symmetric
    asm.jacobian(asm.X0, asm.J, 0.5)
    K = dense(asm.J)
    con = model.constrained
    free = np.setdiff1d(np.arange(model.ndofs), con)
    assert K[np.ix_(free, con)].any()


def test_line_force_is_consistent():
    """The consistent nodal load of a uniform line load on a straight edge: totals equal
    q·length, the slope coordinates along the edge get ±q b²/12 per element end."""
    scene, model = prepare(RUNS / "sze_3_1_end_shear.toml", ["body.strip.divisions=[2,3]"])
    F = model.force_ref.reshape(-1, 9)
    tip = np.arange(2, 12, 3)                      # nodes (2, j), j = 0..3 of the 3x4 grid
    assert np.isclose(F[tip, 2].sum(), 4.0)       # total = 4 per unit length x b = 1
    b = 1.0 / 3
    assert np.allclose(F[tip, 2], 4.0 * b * np.array([0.5, 1.0, 1.0, 0.5]))
    # r_v.z (offset 8): +q b²/12 at the start of the edge, -q b²/12 at its end, interior cancels
    assert np.allclose(F[tip, 8], [4.0 * b**2 / 12, 0.0, 0.0, -4.0 * b**2 / 12], atol=1e-14)
    assert np.allclose(np.delete(F, tip, axis=0), 0.0)


def _frequency_bound_of_every_element(asm):
    """max_e ω_max(K_e, M_e) element by element (no shapes shared): the bound's definition."""
    from ancf_petsc.elements.mass import mass_and_weight
    X0 = asm.layout.X0_local
    best = 0.0
    for lb, block in zip(asm.blocks, asm.model.blocks):
        lb.evaluate(X0, tangent=True)
        m, _ = mass_and_weight(X0, lb.ldofs, block.scale, block.material["density"] * block.thickness)
        for e in range(lb.num_elements):
            M = np.kron(m[e], np.eye(3))
            K = 0.5 * (lb.Ke[e] + lb.Ke[e].T)
            best = max(best, np.linalg.eigvals(np.linalg.solve(M, K)).real.max())
    return np.sqrt(best)


def test_the_frequency_bound_takes_each_element_shape_once():
    """assembly/eigen.element_frequency_bound evaluates one element per shape (elements equal
    up to a translation share K_e and M_e): on the flat §5.4 plate (one shape) and the curved
    §5.2 cylinder octant (one shape per ring of the circumference; a density given to the
    static scene), and on an elasto-plastic
    (layered) plate, it equals the bound taken over every element one by one.  Tolerance
    1e-9: the shapes are the same to SHAPE_QUANTUM = 1e-10 of the element size, and the two
    eigen-solvers (eigvalsh of the Cholesky-transformed matrix, eigvals of M⁻¹K) agree to
    ~1e-12 (measured: 4e-15, 5e-15, 2e-16)."""
    from ancf_petsc.assembly.eigen import (_element_extent, _relative_coordinates, distinct_shapes,
                                           element_frequency_bound)
    for scene, sets, shapes in (("li2021_5_4_pendulum_elastic.toml", ["body.plate.divisions=[6,6]"], 1),
                                ("li2021_5_4_pendulum_plastic.toml", ["body.plate.divisions=[4,4]"], 1),
                                ("li2021_5_2_pinched_cylinder.toml",
                                 ["body.cyl.divisions=[4,4]", "material.mat.density=7.8e-9"], 4)):
        _, model = prepare(RUNS / scene, sets)
        asm = Assembler(model, PETSc.COMM_SELF)
        lb = asm.blocks[0]
        X0 = asm.layout.X0_local
        relative = _relative_coordinates(X0, lb.ldofs)
        assert distinct_shapes(relative, _element_extent(relative)).size == shapes, scene
        bound = element_frequency_bound(asm)
        assert bound == pytest.approx(_frequency_bound_of_every_element(asm), rel=1e-9), scene
