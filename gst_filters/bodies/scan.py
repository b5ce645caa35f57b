"""A raw body mesh (a scan) brought into the body conventions.

A scan comes in the scanner's units and frame, with stray pieces (a
scanner's floating specks, inner shells) and holes (the soles, the crown,
the armpits, wherever the scanner did not see).  :func:`normalise_scan`
makes it a mesh in the package's conventions (metres, z up, feet on z = 0,
facing -y, centred; :mod:`gst_filters.bodies.measure`) and refuses, with
one line saying what and why, a mesh that is not a standing human body.

What it does, in order:

1. **Pieces.**  The connected components (through shared vertices) are
   ranked by area.  The largest is the body; any other of at least
   :data:`PIECE_SHARE` of its area is kept with it (a scan that a hole cut
   in pieces, or a second figure: the shape tests below refuse two bodies);
   the rest are dropped (counted, with their share of the total area).
2. **Up axis.**  ``z`` or ``y`` (given, or the longer of the two extents).
   A y-up figure faces +z (the usual y-up convention); it is turned to z
   up, facing -y, by ``(x, y, z) -> (x, -z, y)`` (a rotation: the left side
   stays at +x).
3. **Shape of a standing figure.**  Its extents along x and y are at most
   :data:`MAX_WIDTH` and :data:`MAX_DEPTH` times its height (a body lying
   down, a box, a chair fail here).
4. **Units.**  ``m``, ``cm`` or ``mm`` (given, or the one that makes the
   height a person's: :data:`HEIGHT_RANGE_M`, the ranges of the three units
   do not overlap).  Scaled to metres, feet (the lowest point) on z = 0.
5. **Legs and torso.**  Horizontal cross-sections (``slice_loops`` of
   :mod:`~gst_filters.bodies.measure`), each loop measured by the area of
   its convex hull (an open loop, where a hole crosses the plane, still has
   one; inconsistently oriented triangles do not matter): at
   :data:`LEG_HEIGHTS` (shins, knees, thighs) the median number of large
   loops must be two, at :data:`TORSO_HEIGHTS` (the waist band) one.  A
   torso without legs, a chair's four legs, two people side by side fail
   here.
6. **Facing.**  The toes point forward: the cross-section at 1 % of the
   height (the feet) reaches further forward beyond the one at 15 % (the
   shins) than it reaches backward (the heels).  A figure facing +y is turned half a turn about z; where the
   feet do not tell (no feet, a difference under :data:`FACING_MARGIN` of
   the height) -y is assumed.
7. **Placement.**  Centred on x = y = 0 at half the height (the hip band
   ``|z - H/2| < 0.02 H``): the mean of its vertices as
   :class:`~gst_filters.bodies.anny.AnnyBodyModel` places the sample bodies
   (``centre="vertices"``, for a mesh on their topology), or the
   area-weighted mean of its triangles (``centre="area"``, for a scan, whose
   vertex density is uneven).
8. **Orientation.**  Where the triangles are consistently oriented and
   enclose a negative volume (an inward-facing mesh), they are flipped.

Holes are kept as they are (the registration ignores them).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull, QhullError

from gst_filters.bodies.measure import slice_loops
from gst_filters.errors import BadMeshError, BadParameterError
from gst_filters.geometry.mesh import face_areas, validate_mesh, vertex_components

__all__ = [
    "UNITS",
    "UP_AXES",
    "HEIGHT_RANGE_M",
    "PIECE_SHARE",
    "MAX_WIDTH",
    "MAX_DEPTH",
    "LEG_HEIGHTS",
    "TORSO_HEIGHTS",
    "FACING_MARGIN",
    "normalise_scan",
    "boundary_edge_mask",
    "vertex_areas",
]

#: metres per unit
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
#: the up axes a scan may have
UP_AXES = ("z", "y")
#: heights (metres) of a standing person: a child of 0.5 m to 2.6 m
HEIGHT_RANGE_M = (0.5, 2.6)
#: a component of at least this share of the largest one's area is kept (a
#: lower leg that a hole cut off has a tenth of the rest; the stray specks
#: and inner shells of a scan are far smaller)
PIECE_SHARE = 0.05
#: largest width (x) of a standing figure, as a share of its height (arms
#: stretched out sideways span about its height; the sample A-pose 0.63)
MAX_WIDTH = 1.25
#: largest depth (y, front to back) of a standing figure, as a share of its
#: height (the sample bodies' is 0.27, from the toes to the buttocks)
MAX_DEPTH = 0.6
#: heights (shares of the height) where a standing figure has two legs:
#: shins, knees, thighs (the crotch of the sample bodies is at 0.47)
LEG_HEIGHTS = tuple(np.round(np.linspace(0.08, 0.40, 9), 4))
#: heights (shares of the height) of the waist band, one torso
TORSO_HEIGHTS = tuple(np.round(np.linspace(0.57, 0.66, 5), 4))
#: a leg's loop has at least this share of the slice's largest hull area,
#: and at least LOOP_MIN_AREA times the height squared
LEG_SHARE = 0.25
#: a torso's loop has at least this share of the slice's largest hull area
#: (an arm at the waist has under a tenth of it)
TORSO_SHARE = 0.4
#: the smallest loop counted, as a share of the height squared (a 1.65 m
#: body's ankle is 1.3e-3, its finger 1e-4)
LOOP_MIN_AREA = 3e-4
#: the feet must reach this share of the height further forward than
#: backward beyond the shins for the facing to count as detected (the
#: sample bodies: 0.09)
FACING_MARGIN = 0.03

#: rotations into z up: the up axis -> 3x3 matrix applied as ``V @ R.T``
_TO_Z_UP = {
    "z": np.eye(3),
    "y": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
}
#: the input axis each axis of the z-up frame comes from (for messages)
_AXIS_NAMES = {"z": ("x", "y", "z"), "y": ("x", "z", "y")}


def vertex_areas(V, F) -> np.ndarray:
    """A third of the area of the triangles around each vertex, (n,)."""
    a = face_areas(V, F) / 3.0
    return np.bincount(F.reshape(-1), weights=np.repeat(a, 3), minlength=V.shape[0])


def boundary_edge_mask(F, n_vertices: int) -> np.ndarray:
    """(m, 3) bool: edge ``(F[t, i], F[t, (i + 1) % 3])`` of triangle t is
    used by no other triangle (a hole's rim, or the mesh's border)."""
    e = np.stack([F, np.roll(F, -1, axis=1)], axis=2).reshape(-1, 2)
    s = np.sort(e, axis=1)
    key = s[:, 0] * np.int64(n_vertices) + s[:, 1]
    _, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    return (cnt[inv] == 1).reshape(-1, 3)


def _count_loops(edges: np.ndarray, n_vertices: int) -> int:
    """Connected components of a set of edges (the boundary loops)."""
    if len(edges) == 0:
        return 0
    used, inv = np.unique(edges.reshape(-1), return_inverse=True)
    inv = inv.reshape(-1, 2)
    G = sp.coo_matrix((np.ones(len(inv)), (inv[:, 0], inv[:, 1])), shape=(len(used), len(used)))
    return int(connected_components(G, directed=False)[0])


def _keep_pieces(V, F):
    """The body's components (module notes, 1): the kept faces and facts."""
    lab = vertex_components(F, V.shape[0])[F[:, 0]]
    area = face_areas(V, F)
    comp_area = np.bincount(lab, weights=area)
    present = np.flatnonzero(np.bincount(lab) > 0)
    main = present[np.argmax(comp_area[present])]
    kept = present[comp_area[present] >= PIECE_SHARE * comp_area[main]]
    keep_face = np.isin(lab, kept)
    total = float(comp_area.sum())
    facts = {
        "components": int(len(present)),
        "components_kept": int(len(kept)),
        "components_dropped": int(len(present) - len(kept)),
        "dropped_area_share": float(area[~keep_face].sum() / total) if total > 0 else 0.0,
    }
    return F[keep_face], facts


def _compact(V, F):
    """Drop unreferenced vertices, keeping the others' order."""
    used = np.zeros(V.shape[0], dtype=bool)
    used[F.reshape(-1)] = True
    if used.all():
        return V, F
    new = np.cumsum(used) - 1
    return V[used], new[F]


def _choose_up(V, up, what: str) -> tuple[str, bool]:
    if up is not None:
        if up not in UP_AXES:
            raise BadParameterError(f"{what}: up axis {up!r}: expected one of {', '.join(UP_AXES)}")
        return up, False
    ext = V.max(axis=0) - V.min(axis=0)
    return ("y" if ext[1] > ext[2] else "z"), True


def _check_upright(V, up: str, what: str) -> None:
    """Module notes, 3 (extents in the file's units, z up)."""
    ext = V.max(axis=0) - V.min(axis=0)
    H = float(ext[2])
    names = _AXIS_NAMES[up]
    if H <= 0:
        raise BadMeshError(f"{what}: flat along its up axis {up}: not a standing body")
    if ext[0] > MAX_WIDTH * H or ext[1] > MAX_WIDTH * H:
        i = 0 if ext[0] >= ext[1] else 1
        raise BadMeshError(
            f"{what}: not a standing body: {ext[i] / H:.2f} times as long along {names[i]} as it is tall "
            f"along {up} (a body lying down? a standing body's width is at most {MAX_WIDTH} of its height)"
        )
    if ext[1] > MAX_DEPTH * H:
        raise BadMeshError(
            f"{what}: not a standing body: its depth (front to back, along {names[1]}) is {ext[1] / H:.2f} "
            f"of its height along {up}, a standing body's is under {MAX_DEPTH} (a box? a chair?)"
        )


def _choose_units(height: float, units, what: str, up: str) -> tuple[str, bool]:
    lo, hi = HEIGHT_RANGE_M
    if units is not None:
        if units not in UNITS:
            raise BadParameterError(f"{what}: units {units!r}: expected one of {', '.join(UNITS)}")
        h = height * UNITS[units]
        if not lo <= h <= hi:
            raise BadMeshError(
                f"{what}: {h:.4g} m tall in {units} (along {up}): a standing person is {lo}-{hi} m; "
                "are the units right?"
            )
        return units, False
    for name, scale in UNITS.items():
        if lo <= height * scale <= hi:
            return name, True
    raise BadMeshError(
        f"{what}: its height {height:.4g} (along {up}) is no standing person's in m, cm or mm "
        f"({lo}-{hi} m): not a whole body, or in other units"
    )


def _hull_areas(V, F, z: float) -> np.ndarray:
    """Convex-hull areas of the loops of the cross-section at height z,
    largest first."""
    P0, P1, loop, _ = slice_loops(V, F, z)
    out = []
    for k in range(int(loop.max()) + 1 if len(loop) else 0):
        pts = np.concatenate([P0[loop == k], P1[loop == k]])
        try:
            out.append(ConvexHull(pts).volume if len(pts) >= 3 else 0.0)  # 2D: .volume is the area
        except QhullError:  # collinear points
            out.append(0.0)
    return np.sort(np.asarray(out))[::-1]


def _big_loops(V, F, fractions, share: float) -> list[int]:
    """Number of large loops at each height (a share of the height)."""
    H = float(V[:, 2].max())
    counts = []
    for f in fractions:
        a = _hull_areas(V, F, f * H)
        counts.append(int(np.sum((a >= share * a[0]) & (a >= LOOP_MIN_AREA * H * H))) if len(a) else 0)
    return counts


def _check_legs_and_torso(V, F, what: str) -> dict:
    """Module notes, 5 (metres, feet on z = 0)."""
    legs = _big_loops(V, F, LEG_HEIGHTS, LEG_SHARE)
    n_legs = int(np.median(legs))
    lo, hi = LEG_HEIGHTS[0], LEG_HEIGHTS[-1]
    if n_legs < 2:
        raise BadMeshError(
            f"{what}: not a standing body: {n_legs} piece{'s' if n_legs != 1 else ''} in its cross-sections "
            f"at {lo:.2f}-{hi:.2f} of its height, where a standing body has two legs (a torso without legs?)"
        )
    if n_legs > 2:
        raise BadMeshError(
            f"{what}: not a standing body: {n_legs} pieces in its cross-sections at {lo:.2f}-{hi:.2f} of its "
            "height, where a standing body has two legs (two people? a chair?)"
        )
    torso = _big_loops(V, F, TORSO_HEIGHTS, TORSO_SHARE)
    n_torso = int(np.median(torso))
    if n_torso != 1:
        lo, hi = TORSO_HEIGHTS[0], TORSO_HEIGHTS[-1]
        raise BadMeshError(
            f"{what}: not a standing body: {n_torso} large pieces in its cross-sections at {lo:.2f}-{hi:.2f} "
            "of its height, where a standing body has one torso (two people side by side?)"
        )
    return {"leg_loops": legs, "torso_loops": torso}


def _section_y_range(V, F, z: float) -> tuple[float, float] | None:
    """Smallest and largest y of the cross-section at height z (None: empty)."""
    P0, P1, _, _ = slice_loops(V, F, z)
    if len(P0) == 0:
        return None
    y = np.concatenate([P0[:, 1], P1[:, 1]])
    return float(y.min()), float(y.max())


def _facing(V, F) -> tuple[str, float | None]:
    """``"-y"``, ``"+y"`` or ``"unknown"`` and the feet's offset: how far
    the front and the back of the feet (at 1 % of the height) lie beyond
    the shins' (at 15 %), summed, as a share of the height (negative:
    towards -y; the sample bodies' toes give -0.09, their heels 0.00)."""
    H = float(V[:, 2].max())
    feet, shins = _section_y_range(V, F, 0.01 * H), _section_y_range(V, F, 0.15 * H)
    if feet is None or shins is None:
        return "unknown", None
    d = (feet[0] - shins[0] + feet[1] - shins[1]) / H
    if d <= -FACING_MARGIN:
        return "-y", d
    if d >= FACING_MARGIN:
        return "+y", d
    return "unknown", d


def _centre(V, F, mode: str) -> np.ndarray:
    """The x, y centre at half the height (module notes, 7)."""
    H = float(V[:, 2].max())
    if mode == "vertices":
        band = np.abs(V[:, 2] - 0.5 * H) < 0.02 * H
        return V[band].mean(axis=0)[:2]
    C = V[F].mean(axis=1)
    band = np.abs(C[:, 2] - 0.5 * H) < 0.02 * H
    a = face_areas(V, F)[band]
    if a.sum() <= 0:
        return np.zeros(2)
    return (a[:, None] * C[band, :2]).sum(axis=0) / a.sum()


def _orientation(V, F) -> tuple[np.ndarray, bool, bool]:
    """Faces flipped outward where consistently oriented; (F, oriented, flipped)."""
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    key = e[:, 0] * np.int64(V.shape[0]) + e[:, 1]
    oriented = len(np.unique(key)) == len(key)
    c = V.mean(axis=0)
    a, b, d = V[F[:, 0]] - c, V[F[:, 1]] - c, V[F[:, 2]] - c
    vol = float(np.einsum("ij,ij->i", a, np.cross(b, d)).sum() / 6.0)
    if oriented and vol < 0:
        return F[:, [0, 2, 1]], True, True
    return F, oriented, False


def normalise_scan(V, F, *, units=None, up=None, centre: str = "area", what: str = "scan"):
    """A raw body mesh in the body conventions (module notes).

    Parameters
    ----------
    V : (n, 3) float, F : (m, 3) int
        the mesh as read (any units, z or y up).
    units : {"m", "cm", "mm"} or None
        the file's units; None: detected from the height.
    up : {"z", "y"} or None
        the file's up axis; None: the longer of the y and z extents.
    centre : {"area", "vertices"}
        how the hip band's centre is found (module notes, 7).
    what : str
        the mesh's name in messages.

    Returns
    -------
    V2 : (n2, 3) float64
        metres, z up, feet on z = 0, facing -y, centred.
    F2 : (m2, 3) int64
        the kept triangles, vertices renumbered in their order.
    report : dict
        ``units``, ``units_detected``, ``up``, ``up_detected``, ``facing``
        (``-y``, ``+y`` turned, or ``unknown``, assumed -y), ``turned``,
        ``feet_offset`` (share of the height), ``components``,
        ``components_kept``, ``components_dropped``, ``dropped_area_share``,
        ``vertices``, ``faces`` (kept), ``boundary_edges``, ``holes``
        (boundary loops), ``consistently_oriented``, ``flipped``,
        ``height_m``, ``leg_loops``, ``torso_loops`` (the counts of the shape
        tests), ``transform`` (4x4, the file's coordinates to the result's).

    Raises
    ------
    BadParameterError
        an unknown unit or up axis.
    BadMeshError
        an empty or malformed mesh, or one that is not a standing human
        body (the message says which test it failed).
    """
    if centre not in ("area", "vertices"):
        raise BadParameterError(f"{what}: centre {centre!r}: expected 'area' or 'vertices'")
    V, F = validate_mesh(V, F, what)
    F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 2] != F[:, 0])]
    if len(F) == 0:
        raise BadMeshError(f"{what}: every triangle repeats a vertex: no surface")
    F, pieces = _keep_pieces(V, F)
    V, F = _compact(V, F)
    up, up_detected = _choose_up(V, up, what)
    R = _TO_Z_UP[up]
    V = V @ R.T
    _check_upright(V, up, what)
    unit, units_detected = _choose_units(float(np.ptp(V[:, 2])), units, what, up)
    s = UNITS[unit]
    V = V * s
    shift = np.array([0.0, 0.0, -V[:, 2].min()])
    V = V + shift
    loops = _check_legs_and_torso(V, F, what)
    facing, offset = _facing(V, F)
    turn = np.diag([-1.0, -1.0, 1.0]) if facing == "+y" else np.eye(3)
    V = V @ turn.T
    c = _centre(V, F, centre)
    V = V - np.array([c[0], c[1], 0.0])
    F, oriented, flipped = _orientation(V, F)
    A = np.eye(4)
    A[:3, :3] = turn @ (s * R)
    A[:3, 3] = turn @ shift - np.array([c[0], c[1], 0.0])
    rim = boundary_edge_mask(F, V.shape[0])
    e = np.stack([F, np.roll(F, -1, axis=1)], axis=2)[rim]
    report = {
        "units": unit,
        "units_detected": units_detected,
        "up": up,
        "up_detected": up_detected,
        "facing": facing,
        "turned": facing == "+y",
        "feet_offset": offset,
        **pieces,
        "vertices": int(V.shape[0]),
        "faces": int(F.shape[0]),
        "boundary_edges": int(rim.sum()),
        "holes": _count_loops(e, V.shape[0]),
        "consistently_oriented": oriented,
        "flipped": flipped,
        "height_m": float(V[:, 2].max()),
        **loops,
        "transform": A.tolist(),
    }
    return V, F, report
