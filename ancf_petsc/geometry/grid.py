"""A shell surface given as a structured grid of points (surface = "grid").

The points are read with meshio, either as the nodes of a structured quadrilateral mesh
(any meshio format: the (i, j) structure is recovered from the quads' connectivity) or
as bare points in grid order with `grid_shape`.  The surface through them is the
tensor-product cubic spline interpolant (not-a-knot ends, or periodic where the body is
periodic in that direction), written per grid cell as a bicubic Hermite patch from the
corner values, u- and v-slopes and cross slopes (the spline restricted to a cell is
that bicubic), so it can be evaluated anywhere: at the grid points themselves (the
default mesh: `divisions` = grid cells) or at any other structured mesh of it.

The parameters are uniform in the grid index, scaled by the mean length of the grid
lines (u in [0, L_u], v in [0, L_v]), so |r_u| ≈ |r_v| ≈ 1 and the ANCF slopes are
those of a near arc-length parameterisation.  A cubic spline reproduces cubics
exactly and interpolates a smooth surface with O(h⁴) position and O(h³) slope error
(tests/test_grid_surface.py measures both).
"""
from pathlib import Path
from typing import Sequence

import numpy as np

from ..arrays import Array, FloatArray, IntArray
from ..limits import MAX_MAGNITUDE

from .errors import GeometryError

__all__ = ["GridSurface", "read_point_grid", "spline_slopes_matrix", "structured_from_quads"]


def spline_slopes_matrix(n: int, h: float, periodic: bool = False) -> FloatArray:
    """D (n, n): the slopes m = D y of the cubic spline through n values y at spacing h.

    Interior rows: m_{i-1} + 4 m_i + m_{i+1} = 3 (y_{i+1} - y_{i-1}) / h (C² continuity).
    Ends: not-a-knot (third derivative continuous at the second and the last-but-one
    knot: m_0 - m_2 = 2 (2 y_1 - y_0 - y_2) / h), which reproduces cubics; with 3 points
    the parabola, with 2 the line.  Periodic: the n values close (y_{n-1} = y_0) and the
    interior rows wrap around."""
    if n < 2:
        raise ValueError("a spline needs two points")
    A, B = np.zeros((n, n)), np.zeros((n, n))
    if periodic:
        m = n - 1                     # distinct knots; the last repeats the first
        if m < 3:
            raise ValueError(f"a periodic direction needs at least 3 distinct points along it, got {m}")
        for i in range(m):
            A[i, (i - 1) % m] += 1.0
            A[i, i] += 4.0
            A[i, (i + 1) % m] += 1.0
            B[i, (i + 1) % m] += 3.0 / h
            B[i, (i - 1) % m] -= 3.0 / h
        A[m, m], A[m, 0] = 1.0, -1.0      # the repeated knot has the first knot's slope
        return np.linalg.solve(A, B)
    if n == 2:
        return np.array([[-1.0, 1.0], [-1.0, 1.0]]) / h
    if n == 3:
        return np.array([[-3.0, 4.0, -1.0], [-1.0, 0.0, 1.0], [1.0, -4.0, 3.0]]) / (2 * h)
    for i in range(1, n - 1):
        A[i, i - 1:i + 2] = (1.0, 4.0, 1.0)
        B[i, i - 1], B[i, i + 1] = -3.0 / h, 3.0 / h
    A[0, 0], A[0, 2] = 1.0, -1.0
    B[0, :3] = np.array([-2.0, 4.0, -2.0]) / h
    A[-1, -1], A[-1, -3] = 1.0, -1.0
    B[-1, -3:] = np.array([2.0, -4.0, 2.0]) / h
    return np.linalg.solve(A, B)


def _hermite(s, h):
    """Cubic Hermite basis at s in [0, 1] on an interval of length h: values (4, ...) and
    derivatives with respect to the parameter; order: value at 0, slope at 0, value at 1,
    slope at 1."""
    s2, s3 = s * s, s * s * s
    H = np.stack([2 * s3 - 3 * s2 + 1, h * (s3 - 2 * s2 + s), -2 * s3 + 3 * s2, h * (s3 - s2)])
    dH = np.stack([6 * s2 - 6 * s, h * (3 * s2 - 4 * s + 1), -6 * s2 + 6 * s, h * (3 * s2 - 2 * s)]) / h
    return H, dH


class GridSurface:
    """The spline surface through points P (n_v, n_u, 3), u along the second index."""

    def __init__(self, P: Array, periodic: Sequence[str] = ()) -> None:
        self.P = np.asarray(P, float)
        nv1, nu1, _ = self.P.shape
        du = np.linalg.norm(np.diff(self.P, axis=1), axis=2).sum(axis=1).mean()
        dv = np.linalg.norm(np.diff(self.P, axis=0), axis=2).sum(axis=0).mean()
        if not (du > 0 and dv > 0):
            raise ValueError(f"the grid lines along {'u' if not du > 0 else 'v'} have no length (coincident points)")
        self.lengths = (float(du), float(dv))
        self.h = (du / (nu1 - 1), dv / (nv1 - 1))
        Du = spline_slopes_matrix(nu1, self.h[0], "u" in periodic)
        Dv = spline_slopes_matrix(nv1, self.h[1], "v" in periodic)
        self.Pu = np.einsum("ik,jkc->jic", Du, self.P)        # ∂r/∂u at the points
        self.Pv = np.einsum("jk,kic->jic", Dv, self.P)        # ∂r/∂v
        self.Puv = np.einsum("jk,kic->jic", Dv, self.Pu)      # ∂²r/∂u∂v

    def evaluate(self, u: Array | float, v: Array | float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """r, r_u, r_v at parameters u, v (arrays of one shape), each (..., 3)."""
        u, v = np.asarray(u, float), np.asarray(v, float)
        shape = u.shape
        u, v = u.ravel(), v.ravel()
        nv1, nu1, _ = self.P.shape
        hu, hv = self.h
        i = np.clip(np.floor(u / hu).astype(int), 0, nu1 - 2)
        j = np.clip(np.floor(v / hv).astype(int), 0, nv1 - 2)
        Hu, dHu = _hermite(u / hu - i, hu)
        Hv, dHv = _hermite(v / hv - j, hv)
        # corner data per point: (4 u-functions) x (4 v-functions) x 3
        C = np.empty((u.size, 4, 4, 3))
        for a, (di, du_) in enumerate(((0, False), (0, True), (1, False), (1, True))):
            for b, (dj, dv_) in enumerate(((0, False), (0, True), (1, False), (1, True))):
                src = (self.Puv if du_ and dv_ else self.Pu if du_ else self.Pv if dv_ else self.P)
                C[:, a, b] = src[j + dj, i + di]
        r = np.einsum("an,bn,nabc->nc", Hu, Hv, C)
        ru = np.einsum("an,bn,nabc->nc", dHu, Hv, C)
        rv = np.einsum("an,bn,nabc->nc", Hu, dHv, C)
        return r.reshape(*shape, 3), ru.reshape(*shape, 3), rv.reshape(*shape, 3)


def structured_from_quads(quads: Array) -> IntArray:
    """(n_v, n_u) point indices of the structured grid whose cells are `quads` (nq, 4),
    u from the first corner quad's first to its second node, v from its first to its
    last (so r_u × r_v follows the quads' orientation).  ValueError if the quads are not
    one structured grid (holes, a corner count other than four, a node of five quads)."""
    quads = np.asarray(quads, np.int64)
    nodes, counts = np.unique(quads, return_counts=True)
    corners = nodes[counts == 1]
    if corners.size != 4 or int(np.max(counts)) > 4:
        raise ValueError(f"the quadrilaterals are not one structured grid: {corners.size} corner points "
                         f"(points in one quad; a grid has 4) and points in up to {int(np.max(counts))} quads")
    edge_quads: dict[frozenset[int], list[int]] = {}
    for q, cyc in enumerate(quads.tolist()):
        for k in range(4):
            edge_quads.setdefault(frozenset((cyc[k], cyc[(k + 1) % 4])), []).append(q)

    def aligned(q, first, pos, node):
        """Quad q's corners as a cell [(0,0), (1,0), (1,1), (0,1)] with `first` at (0,0) and
        `node` at corner `pos` (its cycle rotated, and reversed if its orientation differs)."""
        cyc = quads[q].tolist()
        for c in (cyc, cyc[::-1]):
            k = c.index(first)
            rot = c[k:] + c[:k]
            if rot[pos] == node:
                return rot
        raise ValueError("the quadrilaterals are not one structured grid (inconsistent neighbours)")

    def across(q, a, b):
        other = [p for p in edge_quads[frozenset((a, b))] if p != q]
        return other[0] if other else None

    c0 = int(corners.min())
    q = int(np.flatnonzero((quads == c0).any(axis=1))[0])
    cyc = quads[q].tolist()
    k = cyc.index(c0)
    start = cyc[k:] + cyc[:k]                 # [p00, p10, p11, p01] of the first cell
    rows, used = [], {q}
    while True:
        row, cq = [start], q
        while (nq := across(cq, row[-1][1], row[-1][2])) is not None:      # the next cell in +u
            row.append(aligned(nq, row[-1][1], 3, row[-1][2]))
            used.add(nq)
            cq = nq
        rows.append(row)
        up = across(q, start[3], start[2])                                  # the next row in +v
        if up is None or len(rows) > quads.shape[0]:
            break
        start, q = aligned(up, start[3], 1, start[2]), up
        used.add(up)
    nu = len(rows[0])
    if any(len(r) != nu for r in rows) or len(used) != quads.shape[0]:
        raise ValueError(f"the quadrilaterals are not one structured grid: rows of {sorted({len(r) for r in rows})} "
                         f"cells, {quads.shape[0] - len(used)} quads not reached")
    nv = len(rows)
    G = np.empty((nv + 1, nu + 1), np.int64)
    for j, row in enumerate(rows):
        for i, c in enumerate(row):
            G[j, i], G[j, i + 1], G[j + 1, i + 1], G[j + 1, i] = c
    if np.unique(G).size != G.size:
        raise ValueError("the quadrilaterals are not one structured grid (a point sits at two grid places: "
                         "a closed surface's seam must repeat its points)")
    return G


def read_point_grid(path: str | Path, grid_shape: Sequence[int] | None = None, where: str = "body") -> FloatArray:
    """Points (n_v, n_u, 3) of a structured grid file (meshio): the nodes of its 'quad'
    cells in grid order, or with grid_shape = (n_u, n_v) all its points, u fastest."""
    import meshio
    from pathlib import Path
    if not Path(path).is_file():
        raise GeometryError(f"{where}.points: no file {str(path)!r}")
    import contextlib
    import io
    said = io.StringIO()
    try:
        # meshio prints its own "Error: ..." and calls sys.exit(1) on some unreadable files
        # (empty, truncated, garbage .vtu): both caught here, its words put in our message
        with contextlib.redirect_stdout(said), contextlib.redirect_stderr(said):
            mesh = meshio.read(path)
    except (Exception, SystemExit) as err:      # meshio's ReadError, ValueError, KeyError ... and its exit
        reason = " ".join(said.getvalue().split()) or str(err) or type(err).__name__
        if isinstance(err, SystemExit) and said.getvalue():
            reason = reason.removeprefix("Error: ")
        raise GeometryError(f"{where}.points: meshio cannot read {str(path)!r}: {reason}") from None
    if len(mesh.points) == 0 or mesh.points.ndim != 2:
        raise GeometryError(f"{where}.points: {str(path)!r} holds no points")
    pts = np.zeros((len(mesh.points), 3))
    pts[:, :mesh.points.shape[1]] = mesh.points[:, :3]
    if grid_shape is not None:
        nu1, nv1 = grid_shape
        if nu1 * nv1 != len(pts):
            raise GeometryError(f"{where}.grid_shape = {list(grid_shape)}: {nu1} x {nv1} = {nu1 * nv1} points, "
                                f"but {str(path)!r} holds {len(pts)}")
        P = pts.reshape(nv1, nu1, 3)
    else:
        quads = [c.data for c in mesh.cells if c.type == "quad"]
        if not quads:
            raise GeometryError(f"{where}.points: {str(path)!r} has no quadrilateral cells; give the grid's "
                                "shape with grid_shape = [n_u, n_v] for bare points (u fastest)")
        try:
            G = structured_from_quads(np.concatenate(quads))
        except ValueError as err:
            raise GeometryError(f"{where}.points: {str(path)!r}: {err}") from None
        P = pts[G]
    if min(P.shape[:2]) < 2:
        raise GeometryError(f"{where}.points: a grid needs at least 2 x 2 points, got {P.shape[1]} x {P.shape[0]}")
    if not np.isfinite(P).all():
        raise GeometryError(f"{where}.points: {str(path)!r} holds non-finite coordinates")
    if np.abs(P).max() > MAX_MAGNITUDE:
        raise GeometryError(f"{where}.points: {str(path)!r} holds coordinates of magnitude above {MAX_MAGNITUDE:g} "
                            f"(largest {np.abs(P).max():.3g}): products in the element arithmetic would overflow; "
                            "choose other units")
    return P
