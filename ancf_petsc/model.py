"""The discrete model of a validated scene: meshes, element blocks, constraints, loads.

Rank-agnostic and free of PETSc: every rank builds the same Model (structured meshes
are cheap); the assembler then evaluates only its own part of each block.
Global numbering: node-major, bodies in scene order; a node of a 3-D body carries nine
coordinates [r, r_u, r_v], a node of a `dimension = 2` body (in-plane membrane problem in
the x-y plane, Li et al. §5.3) only the six in-plane ones [r.x, r.y, r_u.x, r_u.y, r_v.x,
r_v.y].  `node_dof[n, k]` is the global index of slot k (0..8 of [r, r_u, r_v]) of node n,
or -1 where the body does not carry it; element dof arrays hold those -1 too, and the
assembler lets the kernels read 0 there (the plane z = 0) and drops their rows.
"""
from dataclasses import dataclass, field
from typing import Any, Callable, Optional, Sequence

import math
from pathlib import Path

import numpy as np

from .constraints import rigid
from .constraints.joints import BODY_JOINT_TYPES, JOINT_COORDS, BodyJoint, JointEquations, joint_equations
from .elements import shape
from .elements.mass import mass_and_weight
from .elements.pressure import pressure_force, pressure_rule
from .geometry.mesh import DOFS_PER_NODE, SelectorError, build_shell_mesh, edge_elements, select_elements, select_nodes
from .geometry.errors import GeometryError
from .geometry.patches import make_patch
from .geometry.seams import merge_nodes
from .machine import available_memory

__all__ = ["EdgeMoment", "ElementBlock", "GLOBAL_QUANTITIES", "LONGEST_RUN_S", "MAX_STEPS", "Model",
           "ModelError", "PER_BODY_BYTES", "PLANE_SLOTS", "RigidBody", "STEP_COST_FIXED",
           "STEP_COST_PER_COORDINATE", "WARN_RUN_S", "available_memory", "build_model", "check_memory",
           "check_run_length", "estimated_memory", "run_length"]


# probe quantities of whole bodies (no node set)
GLOBAL_QUANTITIES = ("load_factor", "energy_strain", "volume_change", "eps_p_max", "energy_kinetic", "energy_potential",
                     "work_plastic", "work_external", "constraint_residual")


class ModelError(ValueError):
    pass


@dataclass
class ElementBlock:
    """The shell elements of one body and everything reference-state about them."""
    body: str
    dofs: np.ndarray          # (ne, 36) global coordinate indices
    scale: np.ndarray         # (12,) slope scale factors (same for all elements of a body)
    weights: np.ndarray       # (ngp,)
    tables: np.ndarray        # (ngp, 6, 12) canonical shape tables
    thickness: float
    material: dict
    thickness_points: int     # 0: elastic resultants; > 0: Gauss layers with the material law
    dimension: int = 3        # 2: in-plane membrane (slots without z), see the module docstring
    full_dofs: Optional[np.ndarray] = None   # (ne, 36) indices into X0_full.ravel() (all nine slots)


@dataclass
class EdgeMoment:
    """A conservative distributed moment on an edge (see loads.edge_moment)."""
    dofs: np.ndarray          # (ne, 36)
    across: np.ndarray        # (ne, ngp, 12) ∂S/∂(across-edge parameter), scaled
    ds: np.ndarray            # (ne, ngp) reference length element times weight
    moment: np.ndarray        # (3,) moment per unit length
    basis: np.ndarray         # (3, 2) c1, c2 spanning the plane normal to the moment axis
    time_function: str = "constant"


@dataclass
class FollowerPressure:
    """A pressure normal to the deformed surface (elements/pressure.py) on a set of elements."""
    dofs: np.ndarray          # (ne, 36)
    scale: np.ndarray         # (ne, 12) slope scale factors
    pressure: np.ndarray      # (ne,) force per area at load factor 1 (φ = 1), along r_u × r_v
    time_function: str = "constant"


@dataclass
class RigidBody:
    """A rigid body in natural coordinates [r, e1, e2, e3] (constraints/rigid.py)."""
    name: str
    mass: float
    inertia: np.ndarray       # (3, 3) about the centre of mass, body axes
    J: np.ndarray             # (3, 3) second moments ½ tr(I) 1 - I
    dofs: np.ndarray          # (12,) global coordinate indices
    M: np.ndarray             # (12, 12) constant mass matrix
    box: Optional[np.ndarray] = None    # (3,) edge lengths of the box drawn in fields.xdmf (body axes), or None


@dataclass
class Model:
    meshes: dict
    num_nodes: int
    X0: np.ndarray                      # (ndofs,) reference coordinates
    blocks: list
    constrained: np.ndarray             # sorted constrained coordinate indices
    prescribed: np.ndarray              # displacement at load factor 1 of each constrained coordinate
    force_ref: np.ndarray               # (ndofs,) conservative load vector at load factor 1
    edge_moments: list = field(default_factory=list)
    force_groups: dict = field(default_factory=dict)   # time function -> load vector (dynamics)
    node_sets: dict = field(default_factory=dict)
    node_dof: Optional[np.ndarray] = None         # (num_nodes, 9) global coordinate index per slot, -1 if absent
    master: Optional[np.ndarray] = None           # (num_nodes,) the node whose coordinates each node shares (seams)
    X0_full: Optional[np.ndarray] = None          # (num_nodes, 9) reference slots of every node (z = 0 in 2-D)
    joints: JointEquations = field(default_factory=JointEquations)   # dynamics: with multipliers
    gravity: Optional[np.ndarray] = None          # (ndofs,) consistent gravity force of the 'constant' loads
    rigid_bodies: list = field(default_factory=list)
    V0: Optional[np.ndarray] = None               # (ndofs,) initial velocities (rigid bodies' velocity, angular_velocity)
    moments: list = field(default_factory=list)     # (rigid body index, moment (3,), time function)
    pressures: list = field(default_factory=list)   # FollowerPressure of each follower pressure and body

    @property
    def follower_loads(self) -> list:
        """The loads that depend on the deformation (assembled with their stiffness): the
        edge moments, then the follower pressures."""
        return [*self.edge_moments, *self.pressures]

    @property
    def ndofs(self) -> int:
        return int(self.X0.size)

    def extent(self) -> float:
        """The model's size: the largest extent of its reference positions along x, y or z
        (shell nodes and rigid bodies' points; 1 for a model of no extent)."""
        assert self.node_dof is not None      # (build_model sets it)
        slots = self.node_dof[:, :3]
        # (a 2-D body has no z slots; an axis with none contributes nothing)
        xyz = [self.X0[np.concatenate([slots[:, c][slots[:, c] >= 0]] +
                                      [np.asarray([rb.dofs[c]], np.int64) for rb in self.rigid_bodies])] for c in range(3)]
        size = max((float(np.ptp(v)) for v in xyz if v.size), default=0.0)
        return size if size > 0 else 1.0

    @property
    def dof_start(self) -> np.ndarray:
        """(num_nodes + 1,) first global coordinate of each node (node-contiguous numbering)."""
        assert self.master is not None and self.node_dof is not None      # (build_model sets both)
        counts = np.where(np.asarray(self.master == np.arange(self.num_nodes)), (self.node_dof >= 0).sum(axis=1), 0)
        return np.concatenate([[0], np.cumsum(counts)])


PLANE_SLOTS = (0, 1, 3, 4, 6, 7)     # the in-plane slots of a dimension = 2 node


def _scatter_add(vec, dofs, values):
    """vec[dofs] += values where dofs >= 0 (absent out-of-plane slots dropped)."""
    dofs, values = np.ravel(dofs), np.ravel(values)
    keep = dofs >= 0
    np.add.at(vec, dofs[keep], values[keep])


def _planar_value(key, value, body_dims):
    if 2 in body_dims and value[2] != 0.0:
        raise ModelError(f"{key}.value: a z component acts on a dimension = 2 (in-plane) body")


def _nodes(model, at, key):
    """The nodes the selectors `at` name, each merged group (geometry/seams.py) by its master
    once: a seam's coordinates are held, loaded and probed once."""
    try:
        idx = np.concatenate([select_nodes(s, model.meshes) for s in at])
    except SelectorError as err:
        raise ModelError(f"{key}: {err}") from None
    idx = np.unique(model.master[idx])
    if idx.size == 0:
        raise ModelError(f"{key}: the selectors {at} match no node")
    return idx


def _edge_points(fixed, side, n):
    x, w = shape.gauss_legendre_01(n)
    pts = [(side, t) if fixed == 0 else (t, side) for t in x]
    return np.array([shape.evaluate(*p) for p in pts]), w


# what each body costs whatever its size: its mesh, numbering, element block, kernels'
# arrays, index sets and node-set selections (measured: one-element bodies, 1 rank, peak
# resident size 0.41 MiB a body from 200 to 800 bodies, growing with the count; 20 000
# reached 24.4 GB, 1.2 MiB a body): taken as 1.5 MiB
PER_BODY_BYTES = 1.5 * 2**20


def estimated_memory(scene: dict[str, Any]) -> float:
    """A rough upper estimate (bytes, all ranks together) of what a run of this scene holds.

    Per shell element: its 36 x 36 COO tangent entries (values, indices, PETSc's COO maps
    and the AIJ copy: ~48 bytes each), the mass values of dynamics and the layered history
    (committed and trial plastic strain, equivalent strain and moduli per layer point);
    per unknown the direct factorisation, whose fill for a structured 2-D mesh under nested
    dissection grows like N log N (taken as 40 log2(N) entries per unknown, 16 bytes each
    with MUMPS' integer work arrays).  It is there to refuse a mesh that cannot fit, before
    anything is allocated, not to size the machine exactly."""
    total = len(scene["body"]) * PER_BODY_BYTES
    unknowns = 0
    for b in scene["body"]:
        if b["type"] != "shell":
            unknowns += 12
            continue
        d0, d1 = b["divisions"]
        ne, nn = d0 * d1, (d0 + 1) * (d1 + 1)
        layers = max(b["thickness_points"], 1)
        total += ne * 1296 * (48 + 8) + ne * b["inplane_points"] ** 2 * layers * 24 * 8
        unknowns += 9 * nn
    total += unknowns * 40 * max(np.log2(max(unknowns, 2)), 1.0) * 16
    return total


def check_memory(scene: dict[str, Any], file: str = "scene", available: Optional[float] = None) -> None:
    """Refuse a scene whose estimated memory exceeds what the machine has free (a run
    would otherwise die in a MemoryError or be killed mid-way)."""
    available = available_memory() if available is None else available
    need = estimated_memory(scene)
    if available is not None and need > available:
        shells = [b for b in scene["body"] if b["type"] == "shell"]
        sizes = ", ".join(f"body.{b['name']}.divisions = {b['divisions']}" for b in shells[:3])
        if len(scene["body"]) > 3:
            sizes = f"{len(scene['body'])} bodies ({sizes}, ...)"
        raise ModelError(f"{file}: {sizes}: the mesh needs about {need / 2**30:.3g} GiB (estimate) but "
                         f"{available / 2**30:.3g} GiB are available; use fewer elements")


# the least time a step costs (seconds, one rank): a fixed part and a part per coordinate,
# below every step cost measured (the §5.4 plate, 1 089 coordinates: 3 ms a step; a 4 x 4
# pendulum, 225: 1.0 ms; the Sze §3.1 strip, 306: 2 ms an increment), so that the estimate
# is a lower bound of the run's length
STEP_COST_FIXED, STEP_COST_PER_COORDINATE = 2e-4, 1e-6
MAX_STEPS = 10**9                      # beyond: no run meant to finish (history rows, counters)
LONGEST_RUN_S = 365 * 86400.0          # refused above: a year of stepping at the least cost
WARN_RUN_S = 86400.0


def run_length(scene: dict[str, Any], model: "Model") -> tuple[int, str, float]:
    """(the analysis' step count at most, the key that sets it, the least time those steps
    take by the STEP_COST model, in seconds)."""
    a = scene["analysis"]
    if a.type == "dynamic":
        steps, key = math.ceil(a.t_end / a.dt - 1e-9), "analysis.dt"
    elif a.type == "arclength":
        steps, key = a.max_steps, "analysis.max_steps"
    elif a.type in ("modal", "buckling"):            # (one eigenproblem: its modes are its "steps")
        steps, key = a.modes, "analysis.modes"
    else:
        steps, key = a.steps, "analysis.steps"
    return steps, key, steps * (STEP_COST_FIXED + STEP_COST_PER_COORDINATE * model.ndofs)


def check_run_length(scene: dict[str, Any], model: "Model", file: str = "scene",
                     warn: Optional[Callable[[str], None]] = None) -> None:
    """Refuse an analysis whose steps could not finish (more than MAX_STEPS, or more than a
    year at the least modelled cost a step); warn (warn(message)) above a day."""
    steps, key, seconds = run_length(scene, model)
    a = scene["analysis"]
    what = (f"t_end / dt = {a.t_end!r} / {a.dt!r} = {steps:.3g} steps" if a.type == "dynamic"
            else f"{steps:.3g} steps")
    if steps > MAX_STEPS or seconds > LONGEST_RUN_S:
        raise ModelError(f"{file}: {key}: {what}, at least {seconds / (365 * 86400):.3g} years of stepping for "
                         f"{model.ndofs} coordinates (at least {STEP_COST_FIXED + STEP_COST_PER_COORDINATE * model.ndofs:.2g} s "
                         f"a step); no run meant to finish")
    if seconds > WARN_RUN_S and warn is not None:
        warn(f"{file}: {key}: {what}: at least {seconds / 86400:.3g} days of stepping at the least cost a step")


def build_model(scene: dict[str, Any], file: str = "scene") -> "Model":
    """The Model of a validated scene (io/scene.py), by concern: meshes and numbering,
    element blocks, rigid bodies, constraints, loads, probe node sets.  Raises ModelError
    naming the file and the key."""
    shells = [b for b in scene["body"] if b["type"] == "shell"]
    meshes = _meshes(shells, file)
    X0_full = np.concatenate([m.X0 for m in meshes.values()]) if meshes else np.zeros((0, DOFS_PER_NODE))
    master = _merged_nodes(scene, shells, meshes, X0_full, file)
    node_dof, count = _numbering(shells, meshes, X0_full, master, file)
    blocks = [_element_block(b, mesh, node_dof, scene["material"][b["material"]])
              for b, mesh in zip(shells, meshes.values())]
    rigid_bodies, X0, V0 = _rigid_bodies(scene, node_dof, X0_full, count)
    model = Model(meshes, sum(m.num_nodes for m in meshes.values()), X0, blocks, np.zeros(0, np.int64),
                  np.zeros(0), np.zeros(X0.size))
    model.node_dof, model.X0_full, model.master = node_dof, X0_full, master
    model.rigid_bodies = rigid_bodies
    model.V0 = V0
    _imperfections(scene, model, file)
    where = _Where(model, shells)
    _constraints(scene, model, where, file)
    _loads(scene, model, where, file)
    _probe_sets(scene, model, where, file)
    return model


def _imperfections(scene: dict[str, Any], model: "Model", file: str) -> None:
    """The reference geometry perturbed by modes ([[imperfection]]): X0 += a φ_k, φ_k the
    k-th mode of a modal or buckling analysis' modes.h5 (its largest position component 1,
    io/output.write_modes), a the amplitude; the perturbed geometry is the stress-free
    reference of everything after (elements, loads, mass).  The shells' coordinates only:
    a rigid body's natural coordinates stay orthonormal."""
    import h5py
    rigid = np.concatenate([rb.dofs for rb in model.rigid_bodies]) if model.rigid_bodies else np.zeros(0, np.int64)
    for i, imp in enumerate(scene.get("imperfection", [])):
        key = f"{file}: imperfection[{i}]"
        path = Path(imp["from"]) / "modes.h5"
        try:
            with h5py.File(path, "r") as f:
                modes = f["modes"]
                if modes.shape[1] != model.ndofs:
                    raise ModelError(f"{key}.from: the modes in {path} have {modes.shape[1]} coordinates, this "
                                     f"model {model.ndofs} (another mesh or another scene?)")
                if imp["mode"] > modes.shape[0]:
                    raise ModelError(f"{key}.mode: {path} holds {modes.shape[0]} modes, mode {imp['mode']} asked for")
                phi = np.array(modes[imp["mode"] - 1])
        except (OSError, KeyError) as err:
            raise ModelError(f"{key}.from: no modes in {path} ({type(err).__name__}: the folder of a modal or "
                             "buckling analysis holds them)") from None
        phi[rigid] = 0.0
        model.X0 = model.X0 + imp["amplitude"] * phi
    if scene.get("imperfection"):
        assert model.node_dof is not None and model.X0_full is not None      # (build_model made them)
        present = model.node_dof >= 0
        model.X0_full = model.X0_full.copy()
        model.X0_full[present] = model.X0[model.node_dof[present]]


class _Where:
    """Lookups shared by the steps of build_model: rigid body by name, a body's dimension,
    the body of a node."""

    def __init__(self, model: "Model", shells: Sequence[dict[str, Any]]) -> None:
        self.rigid_index = {rb.name: k for k, rb in enumerate(model.rigid_bodies)}
        self.dims = {b["name"]: b["dimension"] for b in shells}
        self.body_of_node: Any = (np.concatenate([[name] * m.num_nodes for name, m in model.meshes.items()])
                             if model.meshes else [])


def _meshes(shells, file):
    meshes, offset = {}, 0
    for b in shells:
        key = f"{file}: body.{b['name']}"
        try:
            patch = make_patch(b, key)
        except GeometryError as err:
            raise ModelError(str(err)) from None
        try:
            mesh = build_shell_mesh(b["name"], patch, tuple(b["divisions"]), node_offset=offset)
        except GeometryError as err:
            raise ModelError(f"{key}: {err}") from None
        meshes[b["name"]] = mesh
        offset += mesh.num_nodes
    return meshes


def _merged_nodes(scene, shells, meshes, X0_full, file):
    """master (num_nodes,) of the periodic bodies and the seams (geometry/seams.py)."""
    periodic = {b["name"]: b["periodic"] for b in shells if b.get("periodic")}
    seams = [tuple(s["edges"]) for s in scene.get("seam", [])]
    dims = {b["name"]: b["dimension"] for b in shells}
    for i, (sa, sb) in enumerate(seams):
        da, db = (dims.get(s.partition(":")[0]) for s in (sa, sb))
        if da is not None and db is not None and da != db:
            raise ModelError(f"{file}: seam[{i}].edges: {sa!r} and {sb!r} join a dimension = {da} and a "
                             f"dimension = {db} body (their nodes carry different coordinates)")
    try:
        return merge_nodes(meshes, X0_full, periodic, seams, file)
    except GeometryError as err:
        raise ModelError(str(err)) from None


def _numbering(shells, meshes, X0_full, master, file):
    """node_dof (num_nodes, 9): the global coordinate of each slot, -1 where absent
    (node-major, bodies in scene order, a merged node's slots those of its master, which
    comes first); and the number of shell coordinates."""
    node_dof = np.full(X0_full.shape, -1, np.int64)
    count = 0
    own = master == np.arange(master.size)
    for b, mesh in zip(shells, meshes.values()):
        slots = list(PLANE_SLOTS if b["dimension"] == 2 else range(DOFS_PER_NODE))
        if b["dimension"] == 2 and np.abs(mesh.X0[:, [2, 5, 8]]).max() > 0.0:
            raise ModelError(f"{file}: body.{b['name']}.dimension: a dimension = 2 body must lie in the "
                             "plane z = 0")
        rows = np.arange(mesh.node_offset, mesh.node_offset + mesh.num_nodes)
        fresh = rows[own[rows]]
        n = fresh.size * len(slots)
        block = np.full((fresh.size, DOFS_PER_NODE), -1, np.int64)
        block[:, slots] = count + np.arange(n).reshape(fresh.size, len(slots))
        node_dof[fresh] = block
        count += n
    node_dof[~own] = node_dof[master[~own]]
    return node_dof, count


def _element_block(b, mesh, node_dof, mat):
    _, wts, tab = shape.gauss_tables(b["inplane_points"])
    dofs = node_dof[mesh.elements].reshape(-1, 36)
    full = (DOFS_PER_NODE * mesh.elements[:, :, None] + np.arange(DOFS_PER_NODE)).reshape(-1, 36)
    return ElementBlock(b["name"], dofs, shape.slope_scales(*mesh.element_size), wts, tab,
                        b["thickness"], mat, b["thickness_points"], b["dimension"], full)


def _rigid_bodies(scene, node_dof, X0_full, count):
    """Rigid bodies after all shell nodes: [r, e1, e2, e3], axes parallel to x, y, z at
    the start; returns (bodies, X0, V0) of the whole model."""
    rigid_bodies, X0_rigid = [], []
    rigid_scene = [b for b in scene["body"] if b["type"] == "rigid"]
    for b in rigid_scene:
        inertia = np.array(b["inertia"])
        rigid_bodies.append(RigidBody(b["name"], b["mass"], inertia, 0.5 * np.trace(inertia) * np.eye(3) - inertia,
                                      count + np.arange(12), rigid.mass_matrix(b["mass"], inertia),
                                      _drawn_box(b, inertia)))
        X0_rigid.append(np.concatenate([b["position"], np.eye(3).ravel()]))
        count += 12
    X0 = np.zeros(count)
    X0[node_dof[node_dof >= 0]] = X0_full[node_dof >= 0]
    V0 = np.zeros(count)
    if rigid_bodies:
        X0[rigid_bodies[0].dofs[0]:] = np.concatenate(X0_rigid)
        for rb, b in zip(rigid_bodies, rigid_scene):
            w = np.asarray(b["angular_velocity"])
            V0[rb.dofs] = np.concatenate([b["velocity"], np.cross(w, np.eye(3)).ravel()])   # ė_k = ω × e_k
    return rigid_bodies, X0, V0


def _shell_velocities(scene, model, joints, held, file="scene"):
    """Dynamics' initial velocities of the shells (model.V0): a body's own rigid motion
    v + ω × (r - c) (its keys velocity, angular_velocity, about), else that of the rigid body
    it is jointed to (the first such joint; v_b + ω_b × (r - r_b): what a clamp to a moving
    body demands of the jointed nodes, carried to the whole shell), else rest.  The slopes
    turn with the motion: ṙ_u = ω × r_u, ṙ_v = ω × r_v.  (The integrator then makes the
    velocities consistent with every joint: solvers/dynamic.GeneralizedAlpha.initialize.)
    Coordinates held by [[fix]] (`held`) stay at rest."""
    if model.V0 is None:
        return
    bodies = {b["name"]: b for b in scene["body"]}
    rigid_of = {tuple(rb.dofs): rb for rb in model.rigid_bodies}
    for name, mesh in model.meshes.items():
        b = bodies[name]
        if "velocity_file" in b:
            nodes, field = _velocity_field(b["velocity_file"], mesh, b["periodic"], f"{file}: body.{name}.velocity_file")
            slots = model.node_dof[nodes]
            keep = (slots >= 0) & ~np.isin(slots, list(held))
            model.V0[slots[keep]] = field[keep]
            continue
        if any(k in b for k in ("velocity", "angular_velocity")):
            v, w = np.asarray(b.get("velocity", [0.0] * 3)), np.asarray(b.get("angular_velocity", [0.0] * 3))
            c = np.asarray(b.get("about", [0.0] * 3))
        else:
            nodes = set(range(mesh.node_offset, mesh.node_offset + mesh.num_nodes))
            carrier = next((body for _, jn, body in joints if body is not None and nodes & set(map(int, jn))), None)
            if carrier is None:
                continue
            rb = bodies[rigid_of[tuple(carrier)].name]
            v, w, c = (np.asarray(rb[k], float) for k in ("velocity", "angular_velocity", "position"))
        nodes = np.unique(model.master[mesh.node_offset:mesh.node_offset + mesh.num_nodes])
        X = model.X0_full[nodes]
        field = np.hstack([v + np.cross(w, X[:, 0:3] - c), np.cross(w, X[:, 3:6]), np.cross(w, X[:, 6:9])])
        slots = model.node_dof[nodes]
        keep = (slots >= 0) & ~np.isin(slots, list(held))
        model.V0[slots[keep]] = field[keep]


def _velocity_field(table: dict, mesh: Any, periodic: Sequence[str], key: str) -> tuple[np.ndarray, np.ndarray]:
    """The nodes of a shell and their initial (ṙ, ṙ_u, ṙ_v) (n, 9) from a velocity file's rows
    (io/scene._read_velocity_file): each node takes the row at its reference position (within
    1e-6 of the body's size; every node one row).  Without the slopes' columns, ṙ_u and ṙ_v
    are the derivatives of the nodal velocities along the node grid, by second-order
    differences in the parameters (central inside, one-sided at an open edge, wrapped where
    the body is periodic): exact for a velocity linear in the parameters (a rigid motion of
    a flat body), O(h²) otherwise."""
    rows = np.asarray(table["rows"], float)
    nu1, nv1 = mesh.grid_shape
    X = mesh.X0[:, :3]
    size = float(np.ptp(X, axis=0).max()) or 1.0
    # each node's row: one within the tolerance of its reference position (rows sorted by x,
    # the candidates of a node found by bisection)
    tol = 1e-6 * size
    order = np.argsort(rows[:, 0], kind="stable")
    xs = rows[order, 0]
    first, last = np.searchsorted(xs, X[:, 0] - tol), np.searchsorted(xs, X[:, 0] + tol, side="right")
    nearest = np.empty(len(X), np.int64)
    for n in range(len(X)):                      # (set-up, once: a few candidates a node)
        candidates = order[first[n]:last[n]]
        dist = np.sqrt(((rows[candidates, :3] - X[n]) ** 2).sum(axis=1)) if len(candidates) else np.zeros(0)
        if not len(dist) or float(np.min(dist)) > tol:
            away = float(np.sqrt(((rows[:, :3] - X[n]) ** 2).sum(axis=1)).min())
            raise ModelError(f"{key}: {table['file']} has no row at node ({n % nu1}, {n // nu1}) of body {mesh.name}, "
                             f"reference position {X[n].tolist()} (the nearest row is {away:.3g} away)")
        nearest[n] = candidates[int(np.argmin(dist))]
    field = np.zeros((len(X), 9))
    field[:, :3] = rows[nearest, 3:6]
    if rows.shape[1] == 12:
        field[:, 3:9] = rows[nearest, 6:12]
    else:
        v = field[:, :3].reshape(nv1, nu1, 3)
        a, b = mesh.element_size
        field[:, 3:6] = _grid_derivative(v, 1, a, "u" in periodic).reshape(-1, 3)
        field[:, 6:9] = _grid_derivative(v, 0, b, "v" in periodic).reshape(-1, 3)
    nodes = mesh.node_offset + np.arange(len(X))
    return nodes, field


def _grid_derivative(v: np.ndarray, axis: int, h: float, periodic: bool) -> np.ndarray:
    """∂v/∂s along a grid axis of spacing h: central differences, one-sided second order at
    open ends, wrapped on a periodic axis (whose last node row is its first)."""
    w = np.moveaxis(v, axis, 0)
    out = np.empty_like(w)
    out[1:-1] = (w[2:] - w[:-2]) / (2 * h)
    if periodic:
        out[0] = out[-1] = (w[1] - w[-2]) / (2 * h)
    elif len(w) > 2:
        out[0] = (-3 * w[0] + 4 * w[1] - w[2]) / (2 * h)
        out[-1] = (3 * w[-1] - 4 * w[-2] + w[-3]) / (2 * h)
    else:
        out[0] = out[-1] = (w[1] - w[0]) / h
    return np.moveaxis(out, 0, axis)


def _constraints(scene, model, where, file):
    """Fixed and prescribed coordinates, joints (statics holds those to the ground)."""
    node_dof, rigid_bodies, X0 = model.node_dof, model.rigid_bodies, model.X0
    rigid_index, dims, body_of_node = where.rigid_index, where.dims, where.body_of_node
    # constraints: fix first, prescribe overrides (a coordinate listed twice keeps the last)
    disp = {}

    def held(n, coords, key):
        idx = [int(node_dof[n, c]) for c in coords if node_dof[n, c] >= 0]
        if not idx:
            raise ModelError(f"{key}.coords: none of these coordinates exists on node {n} of the "
                             f"dimension = 2 body {body_of_node[n]!r} (it has no z components)")
        return idx

    for i, f in enumerate(scene["fix"]):
        for name in [sel for sel in f["at"] if sel in rigid_index]:       # a rigid body held in place
            for d in rigid_bodies[rigid_index[name]].dofs:
                disp[int(d)] = 0.0
        shell_sel = [sel for sel in f["at"] if sel not in rigid_index]
        if not shell_sel:
            continue
        for n in _nodes(model, shell_sel, f"{file}: fix[{i}].at"):
            for d in held(n, f["coords"], f"{file}: fix[{i}]"):
                disp[d] = 0.0
    for i, sy in enumerate(scene.get("symmetry", [])):
        for sel in sy["at"]:
            for d in _symmetry_coordinates(model, sy, sel, f"{file}: symmetry[{i}]"):
                disp[d] = 0.0
    for i, p in enumerate(scene["prescribe"]):
        for n in _nodes(model, p["at"], f"{file}: prescribe[{i}].at"):
            for d in held(n, p["coords"], f"{file}: prescribe[{i}]"):
                disp[d] = p["value"]
    # joints to the ground: statics holds their coordinates (the same solution, reactions
    # from the eliminated rows); dynamics keeps them as equations with multipliers
    joints = []
    body_joints = []                                  # the rigid bodies' joints (revolute, prismatic, distance)
    hinged: dict[str, dict[int, set[int]]] = {}      # to -> node -> slots held by hinges
    for i, j in enumerate(scene["joint"]):
        nodes = _nodes(model, j["at"], f"{file}: joint[{i}].at") if j["at"] else np.zeros(0, np.int64)
        body = None if j["to"] == "ground" else rigid_bodies[rigid_index[j["to"]]].dofs
        if body is not None and any(dims[body_of_node[n]] == 2 for n in nodes):
            raise ModelError(f"{file}: joint[{i}].to: a dimension = 2 body cannot be joined to a rigid body")
        if j["type"] in BODY_JOINT_TYPES:
            body_joints.append(BodyJoint(j["type"], rigid_index[j["body"]],
                                         None if j["to"] == "ground" else rigid_index[j["to"]],
                                         np.asarray(j["point"], float),
                                         None if "axis" not in j else np.asarray(j["axis"], float),
                                         None if "to_point" not in j else np.asarray(j["to_point"], float)))
            continue
        if j["type"] != "hinge":
            joints.append((j["type"], nodes, body))
            continue
        for sel in j["at"]:
            edge = sel.partition(":")[2].strip()[0]            # u = const: the edge runs along v
            for n in _nodes(model, [sel], f"{file}: joint[{i}].at"):
                hinged.setdefault(j["to"], {}).setdefault(int(n), set()).update(JOINT_COORDS[f"hinge_{edge}"])
    # hinges: a node on two hinged edges (a corner) holds the union of both edges' slots, once
    for to, slots_of in hinged.items():
        body = None if to == "ground" else rigid_bodies[rigid_index[to]].dofs
        groups: dict[tuple[int, ...], list[int]] = {}
        for n, slots in slots_of.items():
            groups.setdefault(tuple(sorted(slots)), []).append(n)
        for slots, nodes in groups.items():
            joints.append((slots, np.array(nodes), body))
    model.joints = joint_equations(joints, X0, node_dof, body_joints,
                                   np.array([rb.dofs for rb in rigid_bodies], np.int64).reshape(-1, 12))
    _shell_velocities(scene, model, joints, held=set(disp), file=file)
    held, counts = np.unique(model.joints.held, return_counts=True)
    if np.any(counts > 1):
        c = int(held[counts > 1][0])
        raise ModelError(f"{file}: joint: coordinate {c} is held by more than one joint "
                         "(its equations would be dependent)")
    for c in model.joints.held_coordinates():
        if int(c) in disp:
            node, slot = np.argwhere(node_dof == c)[0]
            raise ModelError(f"{file}: joint: coordinate {slot} of node {node} is "
                             "both held by a joint and fixed or prescribed")
    # (rigid bodies, hence body joints, are in dynamic and modal analyses only: a modal
    # analysis with rigid bodies keeps the joints as equations, the saddle point of assembly/eigen.py)
    if scene["analysis"].type != "dynamic" and not rigid_bodies:
        for c in model.joints.held_coordinates():
            disp[int(c)] = 0.0
        model.joints = JointEquations()
    if disp:
        idx = np.array(sorted(disp), dtype=np.int64)
        model.constrained = idx
        model.prescribed = np.array([disp[i] for i in idx])



def _loads(scene, model, where, file):
    """The load vectors by time function, gravity, moments and edge moments."""
    meshes, node_dof, X0_full, blocks, rigid_bodies, X0 = (model.meshes, model.node_dof, model.X0_full, model.blocks,
                                                            model.rigid_bodies, model.X0)
    rigid_index, dims, body_of_node = where.rigid_index, where.dims, where.body_of_node
    # loads grouped by time function (statics: all 'constant'); force_ref is their sum
    model.gravity = np.zeros(X0.size)
    for tf in sorted({ld["time_function"] for ld in scene["load"]}):
        model.force_ref = np.zeros(X0.size)
        for i, ld in enumerate(scene["load"]):
            if ld["time_function"] != tf:
                continue
            key = f"{file}: load[{i}]"
            value = np.asarray(ld["value"])
            if ld["type"] == "gravity":
                # consistent body force ρ h g on every shell (Li et al. Eq. 90's external force)
                heavy = [b for b in blocks if b.material["density"] > 0]
                if not heavy and not rigid_bodies:
                    raise ModelError(f"{key}: gravity needs a material with density > 0 or a rigid body")
                for rb in rigid_bodies:                     # m g on the centre of mass
                    model.force_ref[rb.dofs[:3]] += rb.mass * value
                    if tf == "constant":
                        model.gravity[rb.dofs[:3]] += rb.mass * value
                _planar_value(key, value, {b.dimension for b in heavy})
                for b in heavy:
                    _, w = mass_and_weight(X0_full.ravel(), b.full_dofs, b.scale, b.material["density"] * b.thickness)
                    f = np.einsum("et,l->etl", w, value).reshape(len(b.dofs), 36)
                    _scatter_add(model.force_ref, b.dofs, f)
                    if tf == "constant":
                        _scatter_add(model.gravity, b.dofs, f)
                continue
            if ld["type"] == "moment":
                model.moments.append((rigid_index[ld["body"]], value, tf))
                continue
            if ld["type"] == "pressure":
                _pressure(model, ld, tf, key)
                continue
            if ld["type"] == "force":
                nodes = _nodes(model, ld["at"], f"{key}.at")
                _planar_value(key, value, {dims[body_of_node[n]] for n in nodes})
                for n in nodes:
                    _scatter_add(model.force_ref, node_dof[n, :3], value)
                continue
            for sel in ld["at"]:
                try:
                    mesh, elems, (fixed, side) = edge_elements(sel, meshes)
                except SelectorError as err:
                    raise ModelError(f"{key}.at: {err}") from None
                block = blocks[list(meshes).index(mesh.name)]
                dofs = block.dofs[elems]
                _planar_value(key, value, {block.dimension})
                if block.dimension == 2 and ld["type"] == "edge_moment":
                    raise ModelError(f"{key}.type: edge_moment needs bending: not on the dimension = 2 body "
                                     f"{mesh.name!r}")
                tabs, w = _edge_points(fixed, side, 4)          # 4 points: exact for the quartic-cubic products
                along = 2 if fixed == 0 else 1
                across = 1 if fixed == 0 else 2
                S = tabs * block.scale                            # (ngp, 6, 12)
                X = X0_full.ravel()[block.full_dofs[elems]].reshape(len(elems), 12, 3)
                tang = np.einsum("gt,etl->egl", S[:, along], X)
                ds = np.linalg.norm(tang, axis=2) * w
                if ld["type"] == "line_force":
                    f = np.einsum("eg,gt,l->etl", ds, S[:, 0], value).reshape(len(elems), 36)
                    _scatter_add(model.force_ref, dofs, f)
                else:  # edge_moment
                    mag = np.linalg.norm(value)
                    if mag == 0.0:
                        continue
                    axis = value / mag
                    d0 = np.einsum("gt,etl->egl", S[:, across], X)[0, 0]
                    c1 = d0 - (d0 @ axis) * axis
                    if np.linalg.norm(c1) < 1e-12 * np.linalg.norm(d0):
                        raise ModelError(f"{key}.value: the moment axis is parallel to the edge's cross direction")
                    c1 /= np.linalg.norm(c1)
                    c2 = np.cross(axis, c1)
                    model.edge_moments.append(EdgeMoment(dofs, np.broadcast_to(S[:, across], (len(elems),) + S[:, across].shape).copy(),
                                                         ds, value, np.stack([c1, c2], axis=1)))
        model.force_groups[tf] = model.force_ref
    model.force_ref = sum(model.force_groups.values(), np.zeros(X0.size))


# how far off the plane (relative to the body's size) and off a right angle (radians) a
# reference node may be for its edge to lie on a symmetry plane: a surface interpolated
# through points (surface = "grid") meets its plane at right angles to its interpolation
# error (the Sze roof's grid: 2.6e-6 rad)
SYMMETRY_OFFSET = 1e-6
SYMMETRY_ANGLE = 1e-3


def _symmetry_coordinates(model, sy, sel, key):
    """The coordinates a symmetry plane (normal along axis n) holds on an edge: the node in the
    plane (r.n), the slope along the edge in it (its n component), the slope across the edge
    along the normal (its other two components): the explicit [[fix]] of a symmetry plane.
    The reference edge must lie on the plane and meet it at right angles."""
    body, _, spec = sel.partition(":")
    n, c = sy["axis"], sy["offset"]
    along, across = (6, 3) if spec.strip()[0] == "u" else (3, 6)      # u = const: the edge runs along v
    nodes = _nodes(model, [sel], f"{key}.at")
    X = model.X0_full[nodes]
    mesh = model.meshes[body]
    size = max(float(np.ptp(mesh.X0[:, :3], axis=0).max()), 1e-300)
    plane = f"{'xyz'[n]} = {c:g}"
    checks = ((np.abs(X[:, n] - c) / size, SYMMETRY_OFFSET, "is {d:.3g} off the plane " + plane),
              (np.abs(X[:, along + n]) / np.linalg.norm(X[:, along:along + 3], axis=1), SYMMETRY_ANGLE,
               "has its slope along the edge leaving the plane " + plane),
              (np.linalg.norm(np.delete(X[:, across:across + 3], n, axis=1), axis=1)
               / np.linalg.norm(X[:, across:across + 3], axis=1), SYMMETRY_ANGLE,
               "does not meet the plane " + plane + " at a right angle (its slope across the edge is {a:.3g} rad off "
                                                    "the normal)"))
    for off, tolerance, what in checks:
        bad = np.flatnonzero(off > tolerance)
        if bad.size:
            k = int(nodes[bad[0]]) - mesh.node_offset
            i, j = k % (mesh.divisions[0] + 1), k // (mesh.divisions[0] + 1)
            raise ModelError(f"{key}.at: {sel!r}: node ({i},{j}) of {body!r} "
                             + what.format(d=off[bad[0]] * size, a=off[bad[0]]))
    coords = [n, along + n] + [across + t for t in range(3) if t != n]
    dofs = model.node_dof[nodes][:, coords]
    return [int(d) for d in dofs.ravel() if d >= 0]


def _pressure(model, ld, tf, key):
    """A pressure load: follower (kept for the assembly, with its load stiffness) or of fixed
    direction (its consistent forces on the reference surface added to the load vector)."""
    weights, tables = pressure_rule()
    for sel in ld["at"]:
        try:
            mesh, elems = select_elements(sel, model.meshes)
        except SelectorError as err:
            raise ModelError(f"{key}.at: {err}") from None
        block = model.blocks[list(model.meshes).index(mesh.name)]
        if block.dimension == 2:
            raise ModelError(f"{key}.type: a pressure acts normal to a surface: not on the dimension = 2 (in-plane) "
                             f"body {mesh.name!r}")
        scale = np.ascontiguousarray(np.broadcast_to(block.scale, (len(elems), 12)))
        values = np.full(len(elems), float(ld["value"]))
        if ld["follower"]:
            model.pressures.append(FollowerPressure(block.dofs[elems], scale, values, tf))
            continue
        F = np.zeros((len(elems), 36))
        pressure_force(model.X0_full.ravel(), np.ascontiguousarray(block.full_dofs[elems]), tables, scale, weights,
                       values, False, F, np.zeros((1, 1, 1)))
        _scatter_add(model.force_ref, block.dofs[elems], F)


def _probe_sets(scene, model, where, file):
    """The node sets of the probes that read nodes."""
    rigid_index, dims, body_of_node = where.rigid_index, where.dims, where.body_of_node
    for p in scene["probe"]:
        if p["quantity"] in GLOBAL_QUANTITIES or p["quantity"].startswith(("angular_momentum.", "momentum.")):
            continue
        if any(sel in rigid_index for sel in p["at"]):
            if not all(sel in rigid_index for sel in p["at"]) or len(p["at"]) != 1:
                raise ModelError(f"{file}: probe {p['name']}.at: a rigid body is probed alone: at = [\"NAME\"]")
            if p["quantity"].split(".")[0] not in ("r", "u", "v", "omega"):
                raise ModelError(f"{file}: probe {p['name']}.quantity: {p['quantity']!r} is not a rigid-body "
                                 "quantity (r.*, u.*, v.*, omega.*, energies, angular_momentum.*)")
            continue
        if p["quantity"].startswith("omega."):
            raise ModelError(f"{file}: probe {p['name']}.quantity: omega.* is a rigid-body quantity")
        nodes = _nodes(model, p["at"], f"{file}: probe {p['name']}.at")
        if p["quantity"].endswith(".z") and all(dims[body_of_node[n]] == 2 for n in nodes):
            raise ModelError(f"{file}: probe {p['name']}.quantity: {p['quantity']!r} on a dimension = 2 "
                             "(in-plane) body, which has no z coordinates")
        model.node_sets[p["name"]] = nodes


def _drawn_box(body, inertia):
    """Edge lengths of the box that shows a rigid body in fields.xdmf: `size` if given,
    else, for an inertia tensor diagonal in body axes, the box of the same mass and second
    moments (J_ii = m a_i² / 12, J = ½ tr(I) 1 - I), e.g. the §5.5 cube of 800 kg and
    533.3 kg m² is drawn with side 2 m; else none (the body is in history.csv only)."""
    if body.get("size") is not None:
        return np.asarray(body["size"], float)
    if np.count_nonzero(inertia - np.diag(np.diag(inertia))):
        return None
    J = 0.5 * np.trace(inertia) - np.diag(inertia)
    return np.sqrt(12.0 * np.maximum(J, 0.0) / body["mass"])
