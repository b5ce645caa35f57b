"""Human body meshes: garment-industry measurements and topology checks.

Conventions of every body in this package (the baked samples and a user's
own mesh once loaded): metres, z up, feet on z = 0, the figure faces -y
(its front is at small y), its left side at +x, A-pose (arms about 45
degrees down, legs straight).

Measurements (:func:`measure_body`) follow the garment-industry habit of a
tape held taut around the body: the girth at a landmark height is the
perimeter of the 2D convex hull of the torso's horizontal cross-section
there.  The arms are not part of a girth: in A-pose they cut a horizontal
slice in loops of their own, and only the torso loop (the loop of largest
enclosed area; at hip level both the pelvis loop and, below the crotch, the
two leg loops) is kept.

Landmark heights, as fractions of the standing height ``H`` (the bands
come from ISO 8559-1 body proportions of adults; the search inside a band
finds the individual's landmark):

- **bust**: the bust point, the highest local maximum of the torso's
  forward reach (local minimum of the smallest y of the slice) in
  ``[0.66 H, 0.77 H]`` (the highest, so that a belly reaching further
  forward than the bust, low in the band, is not taken for it); the most
  forward slice of the band when there is no interior local maximum;
- **waist**: the height of the smallest torso girth in ``[0.57 H, 0.66 H]``
  (the natural waist, between the lowest rib and the iliac crest);
- **hip**: the height of the largest torso girth in ``[0.46 H, 0.56 H]``
  (the seat, over the buttocks), the slice being the convex hull of the
  pelvis loop (or of both leg loops where the slice is below the crotch).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull

from gst_filters.errors import BadMeshError
from gst_filters.geometry.mesh import face_normals, validate_mesh, vertex_components

__all__ = [
    "LANDMARK_BANDS",
    "slice_loops",
    "slice_girth",
    "measure_body",
    "mesh_topology",
    "largest_component",
    "signed_volume",
]

#: landmark search bands, as fractions of the standing height
LANDMARK_BANDS = {
    "bust": (0.66, 0.77),
    "waist": (0.57, 0.66),
    "hip": (0.46, 0.56),
}

#: number of slice heights searched in each band
_BAND_SAMPLES = 41


def _edge_keys(F, n):
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    s = np.sort(e, axis=1)
    return s[:, 0] * np.int64(n) + s[:, 1]


def slice_loops(V, F, z: float):
    """Cross-section of a closed mesh by the plane ``z = const``.

    Parameters
    ----------
    V : (n, 3) float64
    F : (m, 3) int64
        a closed, consistently oriented (outward normals) triangle mesh.
    z : float
        height of the plane (vertices lying exactly on it are nudged up by
        1e-9 so that every crossing is a proper edge crossing).

    Returns
    -------
    P0, P1 : (k, 2) float64
        segment end points in the xy plane, oriented so that every loop
        runs counter-clockwise around the solid it bounds.
    loop : (k,) int64
        loop (connected component of the segment graph) of each segment.
    area : (L,) float64
        signed area enclosed by each loop (positive for an outer boundary).
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    h = V[:, 2] - z
    h = np.where(h == 0.0, 1e-9, h)
    above = h[F] > 0  # (m, 3)
    cnt = above.sum(axis=1)
    cut = (cnt == 1) | (cnt == 2)
    Fc = F[cut]
    if len(Fc) == 0:
        empty = np.zeros((0, 2))
        return empty, empty, np.zeros(0, np.int64), np.zeros(0)
    hc = h[Fc]
    ab = hc > 0
    # the two crossed edges of each triangle: edge (i, i+1) is crossed when
    # its end points are on opposite sides
    i0 = np.array([0, 1, 2])
    i1 = np.array([1, 2, 0])
    crossed = ab[:, i0] != ab[:, i1]  # (k, 3) exactly two True per row
    which = np.argsort(~crossed, axis=1, kind="stable")[:, :2]  # indices of crossed edges
    a = np.take_along_axis(Fc, i0[which], axis=1)
    b = np.take_along_axis(Fc, i1[which], axis=1)
    ha, hb = h[a], h[b]
    t = ha / (ha - hb)
    P = V[a][..., :2] + t[..., None] * (V[b][..., :2] - V[a][..., :2])  # (k, 2, 2)
    # orient: the cross-section of an outward-oriented surface runs along
    # ez x n (counter-clockwise around the solid, seen from above)
    n, _ = face_normals(V, Fc)
    d = np.stack([-n[:, 1], n[:, 0]], axis=1)
    seg = P[:, 1] - P[:, 0]
    flip = (seg * d).sum(axis=1) < 0
    P0 = np.where(flip[:, None], P[:, 1], P[:, 0])
    P1 = np.where(flip[:, None], P[:, 0], P[:, 1])
    # loops: segments sharing a crossed mesh edge are neighbours
    n_v = V.shape[0]
    ka = np.minimum(a, b) * np.int64(n_v) + np.maximum(a, b)  # (k, 2) edge keys
    _, inv = np.unique(ka.reshape(-1), return_inverse=True)
    inv = inv.reshape(-1, 2)
    k = len(Fc)
    ne = inv.max() + 1
    rows = np.repeat(np.arange(k), 2)
    A = sp.coo_matrix((np.ones(2 * k), (rows, inv.reshape(-1))), shape=(k, ne)).tocsr()
    G = sp.bmat([[None, A], [A.T, None]])
    _, lab = connected_components(G, directed=False)
    loop = lab[:k]
    _, loop = np.unique(loop, return_inverse=True)
    cr = 0.5 * (P0[:, 0] * P1[:, 1] - P1[:, 0] * P0[:, 1])
    area = np.bincount(loop, weights=cr)
    return P0, P1, loop.astype(np.int64), area


def slice_girth(V, F, z: float, *, torso_only: bool = True, legs: bool = False):
    """Convex-hull perimeter (metres) of the torso cross-section at height z.

    Parameters
    ----------
    torso_only : bool
        keep only the loop of largest enclosed area (drops the arms); when
        False every loop counts.
    legs : bool
        with ``torso_only``, also keep loops of at least half the largest
        area (the two legs of a slice below the crotch).

    Returns
    -------
    girth : float
        perimeter in metres (0.0 when the plane misses the mesh).
    front_y : float
        the smallest y of the kept loops (the most forward point).
    """
    P0, _, loop, area = slice_loops(V, F, z)
    if len(P0) == 0:
        return 0.0, np.inf
    if torso_only:
        big = area.max()
        keep = area >= (0.5 * big if legs else big)
        pts = P0[keep[loop]]
    else:
        pts = P0
    if len(pts) < 3:
        return 0.0, np.inf
    hull = ConvexHull(pts)
    return float(hull.area), float(pts[:, 1].min())  # 2D: .area is the perimeter


def measure_body(V, F, *, what: str = "body") -> dict:
    """Height, bust, waist and hip of a standing body, in centimetres.

    Parameters
    ----------
    V : (n, 3) float64
        metres, z up, facing -y (see the module notes).
    F : (m, 3) int64
        closed, outward-oriented triangles.
    what : str
        name used in error messages.

    Returns
    -------
    dict
        ``height``, ``bust``, ``waist``, ``hip`` (cm, girths as convex-hull
        perimeters of the torso slice) and ``bust_z``, ``waist_z``,
        ``hip_z`` (landmark heights in cm above the lowest vertex).

    Raises
    ------
    BadMeshError
        a mesh that is not a standing figure (no cross-section in a band).

    Notes
    -----
    Landmarks are searched on ``_BAND_SAMPLES`` evenly spaced heights in each
    band of :data:`LANDMARK_BANDS`, then refined by a parabola through the
    best sample and its neighbours (the girth is re-measured at the refined
    height).
    """
    V, F = validate_mesh(V, F, what)
    z0 = V[:, 2].min()
    H = V[:, 2].max() - z0
    if H <= 0:
        raise BadMeshError(f"{what}: flat mesh (height 0)")
    out = {"height": 100.0 * H}

    def search(band, key, legs):
        zs = z0 + H * np.linspace(band[0], band[1], _BAND_SAMPLES)
        vals = np.array([slice_girth(V, F, z, legs=legs) for z in zs])
        g, fy = vals[:, 0], vals[:, 1]
        if (g <= 0).any():
            raise BadMeshError(
                f"{what}: no closed cross-section between {band[0]:.2f} and {band[1]:.2f} "
                "of the height; is the mesh a standing body, z up, in metres?"
            )
        score = {"bust": fy, "waist": g, "hip": -g}[key]
        i = int(np.argmin(score))
        if key == "bust":
            loc = np.flatnonzero((score[1:-1] < score[:-2]) & (score[1:-1] <= score[2:])) + 1
            if len(loc):
                i = int(loc.max())
        zi = zs[i]
        if 0 < i < len(zs) - 1:
            s0, s1, s2 = score[i - 1], score[i], score[i + 1]
            den = s0 - 2 * s1 + s2
            if den > 0:
                zi = zs[i] + 0.5 * (s0 - s2) / den * (zs[1] - zs[0])
        gz, _ = slice_girth(V, F, zi, legs=legs)
        return 100.0 * gz, 100.0 * (zi - z0)

    for key in ("bust", "waist", "hip"):
        g, zc = search(LANDMARK_BANDS[key], key, legs=(key == "hip"))
        out[key] = g
        out[key + "_z"] = zc
    return out


def mesh_topology(V, F) -> dict:
    """Topological facts of a triangle mesh (pure numpy).

    Returns
    -------
    dict
        ``vertices``, ``faces``, ``components`` (through faces),
        ``boundary_edges`` (edges with one face), ``non_manifold_edges``
        (edges with more than two faces), ``non_manifold_vertices`` (vertices
        whose incident faces form more than one fan), ``unreferenced_vertices``,
        ``closed`` and ``two_manifold`` (bools), ``oriented`` (every interior
        edge used once in each direction).
    """
    V = np.asarray(V)
    F = np.asarray(F, dtype=np.int64)
    n = V.shape[0]
    keys = _edge_keys(F, n)
    uk, cnt = np.unique(keys, return_counts=True)
    # directed edges: a consistently oriented manifold uses each once
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    dk = e[:, 0] * np.int64(n) + e[:, 1]
    oriented = len(np.unique(dk)) == len(dk)
    used = np.zeros(n, bool)
    used[F.reshape(-1)] = True
    lab = vertex_components(F, n)
    comps = len(np.unique(lab[used])) if used.any() else 0
    # vertex manifoldness: faces around v connected through edges at v
    m = F.shape[0]
    corner_v = F.reshape(-1)
    corner_f = np.repeat(np.arange(m), 3)
    # link edges: for each face corner at v, the two other vertices; faces
    # around v are connected when they share an edge (v, w)
    nm_v = 0
    if m:
        w1 = F[:, [1, 2, 0]].reshape(-1)
        w2 = F[:, [2, 0, 1]].reshape(-1)
        # nodes: corners; connect corners of the same v sharing w
        node_a = np.concatenate([corner_v * np.int64(n) + w1, corner_v * np.int64(n) + w2])
        node_c = np.concatenate([np.arange(3 * m), np.arange(3 * m)])
        _, key_id = np.unique(node_a, return_inverse=True)
        A = sp.coo_matrix((np.ones(len(node_c)), (node_c, key_id)), shape=(3 * m, key_id.max() + 1)).tocsr()
        G = sp.bmat([[None, A], [A.T, None]])
        _, lab2 = connected_components(G, directed=False)
        fan = lab2[: 3 * m]
        pairs = np.unique(np.stack([corner_v, fan], axis=1), axis=0)
        fans_per_v = np.bincount(pairs[:, 0], minlength=n)
        nm_v = int((fans_per_v > 1).sum())
    del corner_f
    out = {
        "vertices": int(n),
        "faces": int(m),
        "components": int(comps),
        "boundary_edges": int((cnt == 1).sum()),
        "non_manifold_edges": int((cnt > 2).sum()),
        "non_manifold_vertices": nm_v,
        "unreferenced_vertices": int((~used).sum()),
        "oriented": bool(oriented),
    }
    out["closed"] = out["boundary_edges"] == 0
    out["two_manifold"] = out["non_manifold_edges"] == 0 and nm_v == 0
    return out


def largest_component(V, F):
    """Keep the connected component with the most faces; drop the rest.

    Returns
    -------
    V2 : (n2, 3) float64
    F2 : (m2, 3) int64
        the component, vertices renumbered in their original order.
    keep : (n,) bool
        which original vertices were kept.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    lab = vertex_components(F, V.shape[0])
    fl = lab[F[:, 0]]
    big = np.bincount(fl).argmax()
    keep = lab == big
    new = np.cumsum(keep) - 1
    return V[keep], new[F[fl == big]], keep


def signed_volume(V, F) -> float:
    """Enclosed volume (positive for outward-oriented closed meshes)."""
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)
