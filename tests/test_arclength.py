"""Crisfield's arc-length driver on problems with analytic equilibrium paths."""
from dataclasses import replace

import numpy as np
import petsc4py

petsc4py.init([])
from petsc4py import PETSc  # noqa: E402

from ancf_petsc.solvers.arclength import run_arclength  # noqa: E402
from ancf_petsc.solvers.settings import ArcLengthSettings  # noqa: E402


def g(u):
    """Softening-stiffening spring: g = u(u-1)(u-2)/2; limit points at u = 1 ± 1/√3."""
    return 0.5 * u * (u - 1) * (u - 2)


def dg(u):
    return 0.5 * (3 * u * u - 6 * u + 2)


class SeriesModel:
    """dof 0: u, the nonlinear spring's end; dof 1: v, where the load λ acts through a
    linear spring k in series (k < 0.5 makes v snap back).  With k = None the model has
    one unknown u and R = g(u) - λ (snap-through in λ)."""

    def __init__(self, k=None):
        self.k = k
        n = 1 if k is None else 2
        self.x = PETSc.Vec().createSeq(n, comm=PETSc.COMM_SELF)
        self.X0 = self.x.duplicate()
        self.X0.set(0.0)
        self.start = self.X0                    # (the path starts at the reference)
        self.J = PETSc.Mat().createDense((n, n), comm=PETSc.COMM_SELF)
        self.J.setUp()
        self.commits = 0

    def residual(self, x, f, lam):
        a = x.getArray(readonly=True)
        if self.k is None:
            f.setArray([g(a[0]) - lam])
        else:
            u, v = a
            f.setArray([g(u) - self.k * (v - u), self.k * (v - u) - lam])

    def jacobian(self, x, J, lam):
        a = x.getArray(readonly=True)
        if self.k is None:
            J.setValues([0], [0], [[dg(a[0])]])
        else:
            k = self.k
            J.setValues([0, 1], [0, 1], [[dg(a[0]) + k, -k], [-k, k]])
        J.assemble()

    def load_vector(self, x, v):
        v.setArray([1.0] if self.k is None else [0.0, 1.0])

    def force_scale(self, lam):
        """The load's size |λ F| (|F| = 1), at least |F|: the forces in equilibrium."""
        return max(1.0, abs(lam))

    def commit(self, x):
        self.commits += 1

    def arclength_metric(self):
        m = self.x.duplicate()
        m.set(1.0)
        return m


SETTINGS = ArcLengthSettings(tolerance=1e-10, max_iterations=20, max_steps=400, max_cutbacks=8,
                             desired_iterations=4, arc_length=0.05, max_arc_length=0.1)


def trace(model, stop_u, opts):
    opts.setValue("ksp_type", "preonly")
    opts.setValue("pc_type", "lu")
    opts.setValue("pc_factor_mat_solver_type", "petsc")     # dense 1x1 / 2x2 matrices
    pts = []

    def on_step(rec):
        pts.append((*rec.state.getArray(readonly=True).copy(), rec.load_factor, rec.iterations))
        return rec.state.getArray(readonly=True)[0] > stop_u

    steps, its, stopped = run_arclength(SETTINGS, model, on_step, log=lambda *a: None)
    assert stopped
    return np.array(pts)


def test_snap_through_one_dof(petsc_options):
    pts = trace(SeriesModel(), 2.6, petsc_options)
    u, lam = pts[:, 0], pts[:, 1]
    assert np.allclose(lam, g(u), atol=1e-9)                 # on the analytic path
    assert np.all(np.diff(u) > 0)                            # never doubles back along the path
    # both limit points passed: the load rose to the maximum, fell to the minimum, rose again
    umax, umin = 1 - 1 / np.sqrt(3), 1 + 1 / np.sqrt(3)
    assert u.min() < umax and u.max() > 2.5
    assert abs(lam.max() - g(umax)) < 1e-3 or lam.max() > g(umax) - 1e-3
    k_max = np.argmax(lam[u < 1.0])
    assert abs(u[k_max] - umax) < 0.1
    descending = (u > umax + 0.05) & (u < umin - 0.05)
    assert np.all(np.diff(lam[descending]) < 0)


def test_snap_back_two_dofs(petsc_options):
    k = 0.25
    pts = trace(SeriesModel(k), 2.6, petsc_options)
    u, v, lam = pts[:, 0], pts[:, 1], pts[:, 2]
    assert np.allclose(lam, g(u), atol=1e-9)
    assert np.allclose(v, u + g(u) / k, atol=1e-8)
    assert np.all(np.diff(u) > 0)
    # v, where the load acts, turns back twice (snap-back) and the path follows it
    dv = np.diff(v)
    assert (dv < 0).any()
    turns = np.count_nonzero(np.diff(np.sign(dv)) != 0)
    assert turns == 2
    # the load factor has its two limit points as well
    assert np.count_nonzero(np.diff(np.sign(np.diff(lam))) != 0) == 2


def test_complex_roots_pseudo_line_search():
    """Δq on the circle |Δq| = Δl along x, δq_R pushing further out along x, δq_F along y:
    the line Δq + δq_R + t δq_F misses the circle (complex roots). The correction scales
    δq_R by the largest η that reaches the circle and lands on it."""
    from ancf_petsc.solvers.arclength import constraint_correction
    dl = 2.0
    Q, Rv, F = np.array([dl, 0.0]), np.array([0.7 * dl, 0.3]), np.array([0.1, 1.0])
    eta, dlam = constraint_correction(F @ F, F @ Q, F @ Rv, Q @ Q, Q @ Rv, Rv @ Rv, dl)
    new = Q + eta * Rv + dlam * F
    assert 0.0 < eta < 1.0
    assert abs(np.linalg.norm(new) - dl) < 1e-9 * dl
    # with real roots: η = 1 and the root closer in angle to Δq (not the reversal)
    Rv = np.array([-0.3 * dl, 0.2])
    eta, dlam = constraint_correction(F @ F, F @ Q, F @ Rv, Q @ Q, Q @ Rv, Rv @ Rv, dl)
    new = Q + Rv + dlam * F
    assert eta == 1.0 and abs(np.linalg.norm(new) - dl) < 1e-12 and new @ Q > 0


def trace_controlled(model, dof, stop_u, opts):
    """Displacement control on `dof`: the linear constraint e_dofᵀΔq = Δl."""
    opts.setValue("ksp_type", "preonly")
    opts.setValue("pc_type", "lu")
    opts.setValue("pc_factor_mat_solver_type", "petsc")
    c = model.x.duplicate()
    c.set(0.0)
    c.setValue(dof, 1.0)
    c.assemble()
    pts = []

    def on_step(rec):
        pts.append((*rec.state.getArray(readonly=True).copy(), rec.load_factor, rec.iterations))
        return rec.state.getArray(readonly=True)[0] > stop_u

    run_arclength(SETTINGS, model, on_step, log=lambda *a: None, control=c)
    return np.array(pts)


def test_displacement_control_through_load_limits(petsc_options):
    """Displacement control (analysis.control) of u: both load limit points of the 1-dof
    spring and of the series model pass on the analytic path, u growing by the arc
    length's steps (0.05, at most 0.1) — no roots, no sign choice."""
    for model in (SeriesModel(), SeriesModel(0.25)):
        pts = trace_controlled(model, 0, 2.6, petsc_options)
        u, lam = pts[:, 0], pts[:, -2]
        assert np.allclose(lam, g(u), atol=1e-9)
        du = np.diff(u)
        assert np.all(du > 0) and du.max() <= 0.1 + 1e-12 and u[-1] > 2.6
        assert np.count_nonzero(np.diff(np.sign(np.diff(lam))) != 0) == 2


def test_displacement_control_jumps_a_snap_back_of_the_control(petsc_options):
    """Controlling v of the series model, which snaps back (v turns at u = 1 - 1/√6, where
    dv/du = 1 + g'(u)/k = 0): displacement control cannot follow the turn and, like the
    dynamic snap of a displacement-driven test, lands on the far part of the path with
    the same v (u = 1.83 at v = 1.32).  Every converged point is on the path and v grows;
    none lies on the skipped part (0.6 < u < 1.7).  The cylindrical constraint follows it
    (test_snap_back_two_dofs): control the displacement that does not turn."""
    pts = trace_controlled(SeriesModel(0.25), 1, 2.6, petsc_options)
    u, v, lam = pts[:, 0], pts[:, 1], pts[:, 2]
    assert np.allclose(lam, g(u), atol=1e-9) and np.all(np.diff(v) > 0)
    assert not ((u > 0.6) & (u < 1.7)).any()
    assert (u < 0.6).sum() > 3 and (u > 1.7).sum() > 3


def test_a_stalled_path_is_reported_not_crawled(petsc_options):
    """A path that ends (here the residual is not finite beyond u = 0.95, as for a material
    that fails; in the pinched cylinder with Gerstmayr's return, a snap-back of the
    controlled deflection): converged increments get ever shorter between cut-backs.  The
    driver stops with a message once the arc length is 1e-6 of the first increment's,
    instead of crawling through max_steps increments of nothing."""
    import pytest
    from ancf_petsc.solvers.arclength import ArcLengthFailure

    class Ending(SeriesModel):
        def residual(self, x, f, lam):
            super().residual(x, f, lam)
            if x.getArray(readonly=True)[0] >= 0.95:
                f.set(np.nan)

    model = Ending()
    opts = petsc_options
    opts.setValue("ksp_type", "preonly")
    opts.setValue("pc_type", "lu")
    opts.setValue("pc_factor_mat_solver_type", "petsc")
    c = model.x.duplicate()
    c.set(1.0)
    steps = []
    with pytest.raises(ArcLengthFailure, match="the path stalls here"):
        run_arclength(replace(SETTINGS, max_steps=100000, max_cutbacks=30), model,
                      lambda rec: steps.append(rec.state.getArray(readonly=True)[0]) and False,
                      log=lambda *a: None, control=c)
    assert 0.95 - 1e-6 < steps[-1] < 0.95 and len(steps) < 200


def test_failed_first_increment_halves_the_initial_load_factor(petsc_options):
    """initial_load_factor = 2 puts the first predictor at u = 2, where this model's
    residual is not finite (beyond u = 0.95): the cut-backs must halve the first load
    factor itself (2 -> 1 -> 0.5 -> 0.25) until the first increment converges, and the
    path then starts on the analytic curve."""
    class Ending(SeriesModel):
        def residual(self, x, f, lam):
            super().residual(x, f, lam)
            if x.getArray(readonly=True)[0] >= 0.95:
                f.set(np.nan)

    opts = petsc_options
    opts.setValue("ksp_type", "preonly")
    opts.setValue("pc_type", "lu")
    opts.setValue("pc_factor_mat_solver_type", "petsc")
    settings = replace(SETTINGS, arc_length=None, initial_load_factor=2.0)
    pts = []

    def on_step(rec):
        if rec.step:                       # (step 0: the start)
            pts.append((rec.state.getArray(readonly=True)[0], rec.load_factor))
        return True

    run_arclength(settings, Ending(), on_step, log=lambda *a: None)
    u, lam = pts[0]
    assert abs(lam - g(u)) < 1e-9 and 0.0 < u < 0.95


def test_retrace_watch_tells_unloading_from_a_snap_back():
    """The watch on the stop probe (solvers/arclength.RetraceWatch), on a made-up path of
    one probe value w (to be driven up), the load λ and the increments' plastic work rate:
    w going back while λ falls is flagged only when the increment dissipates almost
    nothing (elastic unloading); a dissipating snap-back, w going back under a rising load,
    and any path without plastic flow are not."""
    from ancf_petsc.solvers.arclength import UNLOADING_DISSIPATION, RetraceWatch

    def watch_along(path, tol=1e-3):
        w = RetraceWatch(np.array([1.0]), 1.0, tol)
        w.start(np.array([0.0]))
        flags = []
        for value, lam, rate in path:
            back, why = w.check(np.array([value]), lam, rate)
            flags.append(why is not None)
            if why is None:
                w.accept(np.array([value]), lam, rate)
        return flags

    loading = [(1.0, 1.0, 5.0), (2.0, 2.0, 5.0), (3.0, 2.5, 4.0)]
    assert watch_along(loading + [(2.9, 2.4, 0.0)]) == [False] * 3 + [True]              # unloading
    assert watch_along(loading + [(2.9, 2.4, 0.5 * UNLOADING_DISSIPATION * 5.0)])[-1]     # almost nothing
    assert not any(watch_along(loading + [(2.9, 2.4, 2.0), (2.8, 2.3, 1.5), (3.2, 2.6, 4.0)]))  # snap-back
    assert not watch_along(loading + [(2.9, 2.7, 0.0)])[-1]             # w back, load rising: not a retrace
    assert not watch_along(loading + [(2.999, 2.4, 0.0)])[-1]           # back by less than tol of 3
    elastic = [(v, lam, 0.0) for v, lam, _ in loading] + [(2.0, 1.0, 0.0)]
    assert not any(watch_along(elastic))                                # no plastic flow: the path itself
