"""Closed and joined surfaces: which nodes of the structured meshes are one node.

A periodic parameter direction (a full cylinder, a closed annulus) makes the last row of
nodes the first; two bodies joined along a common edge share that edge's nodes.  ANCF
makes this a merge of nodes, no constraint equations: where the two parameterisations
agree at the seam, the coincident nodes have equal r, r_u and r_v, and one node with
those nine coordinates carries both sides (the element fields are then C¹ across the
seam in the shared parameter, as inside a patch).  Coincidence is checked, not assumed:
equal positions with different slopes mean the parameterisations differ (a cylinder
joined to a plate whose v runs the other way, a seam where u turns back), which merging
would silently kink; that is an error naming the seam and the slope.

The result is `master` (num_nodes,): the node whose coordinates each node shares, the
lowest index of its group, so that numbering the masters in node order keeps every
node's coordinates contiguous and in order (model._numbering).
"""
from typing import Mapping, Sequence

import numpy as np

from ..arrays import FloatArray, IntArray
from .mesh import SelectorError, ShellMesh, select_nodes
from .errors import GeometryError

__all__ = ["COINCIDENCE", "merge_nodes"]

# two nodes are one when their nine coordinates agree to this fraction of the body's size
# (positions) or of the slope's length (slopes): far above round-off of the patch
# formulas (1e-15), far below any gap a user means (a 1e-9 gap on a 1 m shell is 1 nm)
COINCIDENCE = 1e-9


def _check_coincide(X, a, b, what):
    """Raise GeometryError unless nodes a and b (arrays) have the same nine coordinates."""
    size = max(float(np.ptp(X[:, :3], axis=0).max()), 1e-300)
    gap = np.linalg.norm(X[a, :3] - X[b, :3], axis=1)
    if gap.max() > COINCIDENCE * size:
        k = int(np.argmax(gap))
        raise GeometryError(f"{what}: the two edges do not meet: nodes {int(a[k])} and {int(b[k])} are "
                            f"{gap[k]:.3g} apart (shell size {size:.3g})")
    for slot, name in ((3, "r_u"), (6, "r_v")):
        da = X[a, slot:slot + 3]
        db = X[b, slot:slot + 3]
        diff = np.linalg.norm(da - db, axis=1)
        scale = np.maximum(np.linalg.norm(da, axis=1), np.linalg.norm(db, axis=1))
        bad = diff > COINCIDENCE * np.maximum(scale, 1e-300)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise GeometryError(f"{what}: the edges meet but the parameterisations do not agree there: {name} is "
                                f"{np.round(da[k], 6).tolist()} on one side and {np.round(db[k], 6).tolist()} "
                                "on the other (merged nodes share r, r_u and r_v; join surfaces whose u and v "
                                "run the same way at the seam with equal speed)")


def _union(master, a, b):
    """Merge the groups of nodes a[k] and b[k]; every group's master is its lowest node."""
    for p, q in zip(np.asarray(a).tolist(), np.asarray(b).tolist()):
        while master[p] != p:
            p = master[p]
        while master[q] != q:
            q = master[q]
        if p != q:
            master[max(p, q)] = min(p, q)


def merge_nodes(meshes: Mapping[str, ShellMesh], X0_full: FloatArray, periodic: Mapping[str, Sequence[str]],
                seams: Sequence[tuple[str, str]], file: str = "scene") -> IntArray:
    """master (num_nodes,) of the meshes (dict name -> ShellMesh) with X0_full (num_nodes, 9):
    `periodic` maps a body name to the directions ("u", "v") in which it closes;
    `seams` is a list of (edge selector, edge selector) pairs of bodies joined there."""
    master = np.arange(X0_full.shape[0])
    for name, dirs in periodic.items():
        for d in dirs:
            # an edge's nodes in increasing index are its nodes in order along it
            a, b = (select_nodes(f"{name}:{d}={side}", meshes) for side in (0, 1))
            _check_coincide(X0_full, a, b, f"{file}: body.{name}.periodic = {d!r}")
            _union(master, a, b)
    for i, (sa, sb) in enumerate(seams):
        where = f"{file}: seam[{i}].edges"
        ends = []
        for sel in (sa, sb):
            body, _, spec = sel.partition(":")
            spec = spec.replace(" ", "")
            if body not in meshes or spec not in ("u=0", "u=1", "v=0", "v=1"):
                raise GeometryError(f"{where}: {sel!r} is not an edge of a shell body (BODY:u=0, u=1, v=0 or v=1)")
            try:
                ends.append(select_nodes(sel, meshes))
            except SelectorError as err:
                raise GeometryError(f"{where}: {err}") from None
        a, b = ends
        if a.size != b.size:
            raise GeometryError(f"{where}: {sa!r} has {a.size} nodes and {sb!r} {b.size}: joined edges need the "
                                "same divisions along them")
        # the edges may run either way along the seam: match b to a by position
        if np.linalg.norm(X0_full[a[0], :3] - X0_full[b[0], :3]) > np.linalg.norm(X0_full[a[0], :3] -
                                                                                   X0_full[b[-1], :3]):
            b = b[::-1]
        _check_coincide(X0_full, a, b, where)
        _union(master, a, b)
    while np.any(master[master] != master):    # point every node at its group's master directly
        master = master[master]
    return master
