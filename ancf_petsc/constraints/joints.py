"""Joint equations Φ(q) = 0 of a model (docs/scenes_contract.md, [[joint]]), free of PETSc.

Joints are linear in the absolute nodal and natural coordinates, Φ(q) = G q - g with a
constant G: a `spherical` joint ties a node's position r to its reference point (three
equations per node), a `clamp` ties r, r_u and r_v (nine); to a rigid body (natural
coordinates r_b, e_k, rigid.py) the node's position follows r_b + Σ x̄_k e_k and its
slopes Σ ā_k e_k, with x̄, ā its reference offset and slopes in the body's axes (which
start parallel to x, y, z): again linear, so the constraint Jacobian stays constant.  G is stored as triplets
(equation, coordinate, coefficient) so that the distributed operator (distributed.py)
and the constant constraint Jacobian of the index-3 DAE (Li et al. Eq. 90) come from
the same data.  In dynamics the equations enter with Lagrange multipliers λ, the
generalised constraint force being -Φ_qᵀλ; statics eliminates them as held coordinates.

Joints of rigid bodies (BodyJoint: revolute, prismatic, distance) are written in the 12
natural coordinates z of the body (and the 12 of `to`, another rigid body): a body point
p = P(x̄) z and a body vector u = V(ū) z are linear in z.  Whatever is linear goes into the
triplets; what is not (the alignment of two bodies' axes, a rod's length) is quadratic,
Φ = ½ zᵀQz + bᵀz + c over the 24 coordinates [z_body, z_to] (for the ground, z_to repeats
z_body with zero blocks): its gradient Qz + b, its Hessian the constant Q, its velocity term
żᵀQż (García de Jalón & Bayo, *Kinematic and Dynamic Simulation of Multibody Systems*,
1994, §3: natural coordinates keep every joint linear or quadratic).
"""
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from ..arrays import Array, FloatArray, IntArray
from ..geometry.mesh import DOFS_PER_NODE

__all__ = ["BODY_JOINT_TYPES", "BodyJoint", "JOINT_COORDS", "JointEquations", "body_point", "body_vector",
           "joint_equations"]

BODY_JOINT_TYPES = ("revolute", "prismatic", "distance")

JOINT_COORDS = {"spherical": (0, 1, 2), "clamp": tuple(range(DOFS_PER_NODE)),
                # a hinged edge: the position and the slope along the edge (u = const: r_v;
                # v = const: r_u), the cross slope free to turn about it
                "hinge_u": (0, 1, 2, 6, 7, 8), "hinge_v": (0, 1, 2, 3, 4, 5)}


@dataclass
class JointEquations:
    equation: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))   # (nnz,)
    coordinate: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # (nnz,)
    coefficient: np.ndarray = field(default_factory=lambda: np.zeros(0))          # (nnz,)
    target: np.ndarray = field(default_factory=lambda: np.zeros(0))               # (m,) g
    held: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))       # shell coordinates tied
    # quadratic equations ½ zᵀQz + bᵀz + c of rigid bodies' coordinates z = [z_body, z_to]
    # (after the linear ones and the bodies' normality equations in the multipliers' order)
    quad_bodies: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))   # (nq, 2) body indices
    quad_Q: np.ndarray = field(default_factory=lambda: np.zeros((0, 24, 24)))
    quad_b: np.ndarray = field(default_factory=lambda: np.zeros((0, 24)))
    quad_c: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def quadratic_count(self) -> int:
        return len(self.quad_c)

    def body_pairs(self) -> list[tuple[int, int]]:
        """The pairs of distinct rigid bodies that a quadratic equation couples (a < b)."""
        return sorted({(int(min(a, b)), int(max(a, b))) for a, b in self.quad_bodies if a != b})

    @property
    def count(self) -> int:
        return self.target.size

    def held_coordinates(self) -> IntArray:
        """The shell coordinates the joints tie (statics holds those of ground joints)."""
        return self.held


@dataclass(frozen=True)
class BodyJoint:
    """A joint of a rigid body (index `body` into the model's rigid bodies) to the ground
    (to None) or to another rigid body (index to), in the reference configuration: `point` on
    the axis (revolute, prismatic) or the rod's end on `body` (distance), `axis` (revolute,
    prismatic: its direction), `to_point` (distance: the rod's end on `to` or on the ground)."""
    kind: str
    body: int
    to: Optional[int]
    point: FloatArray
    axis: Optional[FloatArray] = None
    to_point: Optional[FloatArray] = None


def body_point(xbar: Array) -> FloatArray:
    """P (3, 12): the body point r + Σ x̄_k e_k = P z of body coordinates x̄."""
    P = np.zeros((3, 12))
    P[:, :3] = np.eye(3)
    for k in range(3):
        P[:, 3 + 3 * k:6 + 3 * k] = xbar[k] * np.eye(3)
    return P


def body_vector(ubar: Array) -> FloatArray:
    """V (3, 12): the body vector Σ ū_k e_k = V z of body components ū."""
    V = np.zeros((3, 12))
    for k in range(3):
        V[:, 3 + 3 * k:6 + 3 * k] = ubar[k] * np.eye(3)
    return V


def _normals(axis: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The unit axis and two unit vectors normal to it and to each other."""
    a = axis / np.linalg.norm(axis)
    n1 = np.cross(a, np.eye(3)[int(np.argmin(np.abs(a)))])
    n1 /= np.linalg.norm(n1)
    return a, n1, np.cross(a, n1)


def _bilinear(U: FloatArray, W: FloatArray) -> FloatArray:
    """Q of Φ = (Uz)·(Wz) = ½ zᵀQz."""
    return U.T @ W + W.T @ U


def _body_joint_rows(joint: BodyJoint, r_body: FloatArray, r_to: Optional[FloatArray]
                     ) -> tuple[list[tuple[FloatArray, float]], list[tuple[FloatArray, FloatArray, float]]]:
    """The joint's linear rows (coefficients over [z_body, z_to] (24), target) and quadratic
    equations (Q (24, 24), b (24), c).  The body axes start along x, y, z: a point's body
    coordinates are x̄ = point - r0, a direction's are its global components."""
    def over(Ab: FloatArray, At: Optional[FloatArray] = None) -> FloatArray:
        out = np.zeros((Ab.shape[0], 24))
        out[:, :12] = Ab
        if At is not None:
            out[:, 12:] = At
        return out

    linear: list[tuple[FloatArray, float]] = []
    quadratic: list[tuple[FloatArray, FloatArray, float]] = []
    E = np.eye(3)
    p = joint.point
    P = body_point(p - r_body)
    if joint.kind == "distance":
        q = joint.to_point
        assert q is not None
        length = float(np.linalg.norm(p - q))
        if joint.to is None:                          # ½(|P z - q|² - L²)
            D = over(P)
            quadratic.append((D.T @ D, -D.T @ q, 0.5 * (q @ q - length ** 2)))
        else:                                         # ½(|P z_b - P' z_t|² - L²)
            assert r_to is not None
            D = over(P, -body_point(q - r_to))
            quadratic.append((D.T @ D, np.zeros(24), -0.5 * length ** 2))
        return linear, quadratic
    assert joint.axis is not None
    a, n1, n2 = _normals(joint.axis)
    if joint.to is None:
        for c in range(3):                            # the point stays: P z = p
            linear.append((over(P)[c], float(p[c])))
        if joint.kind == "revolute":                  # the axis stays normal to n1, n2
            for n in (n1, n2):
                linear.append((over((n @ body_vector(a))[None])[0], 0.0))
        else:                                         # prismatic: no turn (e1·y, e2·z, e3·x = 0) ...
            linear = [(over((n @ P)[None])[0], float(n @ p)) for n in (n1, n2)]   # ... and no slide across
            for i, j in ((0, 1), (1, 2), (2, 0)):
                linear.append((over((E[j] @ body_vector(E[i]))[None])[0], 0.0))
        return linear, quadratic
    assert r_to is not None
    Pt = body_point(p - r_to)
    if joint.kind == "revolute":
        for c in range(3):                            # the points coincide: P z_b - P' z_t = 0
            linear.append((over(P, -Pt)[c], 0.0))
        for n in (n1, n2):                            # the body's axis normal to the other's n1, n2
            quadratic.append((_bilinear(over(body_vector(a)), over(np.zeros((3, 12)), body_vector(n))),
                              np.zeros(24), 0.0))
        return linear, quadratic
    D = over(P, -Pt)                                  # prismatic: the slide along the other's axis
    for n in (n1, n2):
        quadratic.append((_bilinear(D, over(np.zeros((3, 12)), body_vector(n))), np.zeros(24), 0.0))
    for i, j in ((0, 1), (1, 2), (2, 0)):             # no relative turn: e_i·e'_j = 0
        quadratic.append((_bilinear(over(body_vector(E[i])), over(np.zeros((3, 12)), body_vector(E[j]))),
                          np.zeros(24), 0.0))
    return linear, quadratic


def joint_equations(joints: Sequence[tuple[str | tuple[int, ...], Array, Array | None]], X0: FloatArray,
                    node_dof: IntArray, body_joints: Sequence[BodyJoint] = (),
                    rigid_dofs: Optional[IntArray] = None) -> "JointEquations":
    """joints: [(type or the node slots it ties, nodes, body)] with body None (ground) or the
    12 natural coordinates of a rigid body; body_joints: the rigid bodies' own joints, with
    rigid_dofs (nb, 12) the bodies' natural coordinates; returns JointEquations (a node of an
    in-plane body has no z slots: its spherical joint to the ground holds r.x and r.y).

    A revolute or prismatic joint to the ground is linear in the natural coordinates: the
    body's point p = r_b + Σ x̄_k e_k stays where it was (revolute: three equations), its axis
    Σ ā_k e_k stays normal to two unit vectors n_1, n_2 normal to the axis (two); with the
    body's six normality equations one rotation is left.  Prismatic: the point keeps its
    place across the axis ((p - p0)·n_j = 0, two) and the body does not turn (e1·y = e2·z =
    e3·x = 0, three: with normality they fix the axes).  Between two bodies the alignments and
    a rod's length are quadratic (_body_joint_rows)."""
    eq: list[int] = []
    co: list[int] = []
    cf: list[float] = []
    tg: list[float] = []
    held: list[int] = []

    def _add(equation: int, coordinate: int, coefficient: float) -> None:
        eq.append(equation)
        co.append(coordinate)
        cf.append(coefficient)

    m = 0
    out = JointEquations()
    for jtype, nodes, body in joints:
        slots = JOINT_COORDS[jtype] if isinstance(jtype, str) else jtype
        for n in nodes:
            for slot in slots:
                d = int(node_dof[n, slot])
                if d < 0:
                    continue
                held.append(d)
                _add(m, d, 1.0)
                if body is None:
                    tg.append(X0[d])
                else:
                    comp, vec = slot % 3, slot // 3          # vec 0: r, 1: r_u, 2: r_v
                    if vec == 0:                              # r - r_b - Σ x̄_k e_k
                        _add(m, int(body[comp]), -1.0)
                        xbar = X0[node_dof[n, 0:3]] - X0[body[0:3]]
                    else:                                     # r_α - Σ ā_k e_k
                        xbar = X0[node_dof[n, 3 * vec:3 * vec + 3]]
                    for kk in range(3):
                        if xbar[kk] != 0.0:
                            _add(m, int(body[3 + 3 * kk + comp]), -xbar[kk])
                    tg.append(0.0)
                m += 1
    quad_bodies, quad_Q, quad_b, quad_c = [], [], [], []
    for bj in body_joints:
        assert rigid_dofs is not None
        dofs = np.concatenate([rigid_dofs[bj.body], rigid_dofs[bj.body if bj.to is None else bj.to]])
        r_to = None if bj.to is None else X0[rigid_dofs[bj.to][:3]]
        linear, quadratic = _body_joint_rows(bj, X0[rigid_dofs[bj.body][:3]], r_to)
        for coefficients, target in linear:
            for z, c in enumerate(coefficients):
                if c != 0.0:
                    _add(m, int(dofs[z]), float(c))
            tg.append(target)
            m += 1
        for Q, b, c in quadratic:
            quad_bodies.append((bj.body, bj.body if bj.to is None else bj.to))
            quad_Q.append(Q)
            quad_b.append(b)
            quad_c.append(c)
    if m:
        out.equation = np.array(eq, np.int64)
        out.coordinate = np.array(co, np.int64)
        out.coefficient = np.array(cf)
        out.target = np.array(tg)
        out.held = np.array(held, np.int64)
    if quad_c:
        out.quad_bodies = np.array(quad_bodies, np.int64)
        out.quad_Q, out.quad_b, out.quad_c = np.array(quad_Q), np.array(quad_b), np.array(quad_c)
    return out
