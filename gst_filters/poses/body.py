"""A body posed by its rig, and where a posed body passes through itself.

:func:`pose_body` skins the A-pose body with the pose's bone transforms
(dual-quaternion skinning by default: a bent elbow or a raised arm keeps
its volume; :mod:`.skinning`).  The posed body has the A-pose body's
triangles, so it stays closed and two-manifold; :func:`posed_body_checks`
says so and that no triangle collapsed.

Self-intersection.  MeshLab's test (``self_intersection.self_intersecting_faces``,
outside this room) selects the faces that cross another face;
:func:`self_intersection_report` pairs them (an exact triangle-triangle test
among the selected faces, faces that share a vertex excepted) and names
where each pair is by the bones that dominate the two faces' skin weights.
Each bone belongs to a body part (:func:`body_parts`: the torso, and on
each side the upper arm, forearm, hand, thigh, shin and foot).  A pair on
one part, or on two parts that meet at a joint (the torso and an upper arm
at the armpit, an upper arm and its forearm at the elbow, a thigh and its
shin behind the knee, the torso and a thigh at the groin, the two thighs
at the crotch), is skin folding into itself where the body bends or
touches: a joint's contact area.  Any other pair is the body passing
through itself: a forearm or a hand through the torso, a foot through the
other leg.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from gst_filters.bodies.measure import mesh_topology, signed_volume
from gst_filters.errors import BadMeshError
from gst_filters.poses.kinematics import Rig, skinning_transforms
from gst_filters.poses.motion import sample_motion
from gst_filters.poses.skinning import skin
from gst_filters.poses.spec import Motion

__all__ = [
    "pose_body",
    "face_regions",
    "body_parts",
    "part_joints",
    "PART_PREFIXES",
    "intersecting_pairs",
    "self_intersection_report",
    "posed_body_checks",
    "check_rig_fits",
    "pose_displacement_mm",
    "summarise_self_intersections",
    "posed_frames",
]

#: the body parts of the rig's bones, by the start of the bone's name
#: (MakeHuman's names, the sample rig's); any other bone is the torso's
PART_PREFIXES = (
    ("upperarm", "upper_arm"),
    ("lowerarm", "forearm"),
    ("wrist", "hand"),
    ("metacarpal", "hand"),
    ("finger", "hand"),
    ("upperleg", "thigh"),
    ("lowerleg", "shin"),
    ("foot", "foot"),
    ("toe", "foot"),
)


def check_rig_fits(V, rig: Rig, what: str = "body") -> None:
    """BadMeshError unless the rig has one skinning row per vertex of ``V``."""
    n = len(V)
    if rig.n_vertices != n:
        raise BadMeshError(
            f"{what}: has {n} vertices, its rig skins {rig.n_vertices}; the rig belongs to another body topology"
        )


def pose_body(V, rig: Rig, rotations, translation=None, method: str = "dqs") -> np.ndarray:
    """(n, 3) the A-pose body ``V`` in the pose.

    Parameters
    ----------
    V : (n, 3) float
        the body in its A-pose (the rig's rest pose).
    rig : Rig
    rotations : (b, 3, 3) float
        every bone's rotation (:func:`~.kinematics.bone_rotations`).
    translation : (3,) float, optional
        the root's move (metres).
    method : ``"dqs"`` or ``"lbs"``
    """
    check_rig_fits(V, rig)
    T = skinning_transforms(rig, rotations, translation)
    return skin(V, rig.vertex_bones, rig.vertex_weights, T, method)


def face_regions(rig: Rig, F) -> np.ndarray:
    """(m,) the bone that dominates each face: the largest sum of its three
    vertices' skin weights."""
    F = np.asarray(F, dtype=np.int64)
    n = rig.n_vertices
    W = np.zeros((n, rig.n_bones))
    np.add.at(
        W, (np.repeat(np.arange(n), rig.vertex_bones.shape[1]), rig.vertex_bones.ravel()), rig.vertex_weights.ravel()
    )
    return np.argmax(W[F].sum(axis=1), axis=1)


def body_parts(rig: Rig) -> list:
    """Each bone's body part: ``torso`` or ``upper_arm.L``, ``forearm.L``,
    ``hand.L``, ``thigh.L``, ``shin.L``, ``foot.L`` (and ``.R``)."""
    out = []
    for name in rig.labels:
        side = name[-2:] if name.endswith((".L", ".R")) else ""
        part = next((p for prefix, p in PART_PREFIXES if name.startswith(prefix)), "torso")
        out.append(part + side if part != "torso" else "torso")
    return out


def part_joints(rig: Rig, parts=None) -> set:
    """The pairs of body parts that meet at a joint (frozensets): a bone of
    one is the parent of a bone of the other; and the two thighs."""
    parts = body_parts(rig) if parts is None else parts
    out = {frozenset(("thigh.L", "thigh.R"))}
    for b, p in enumerate(rig.parents.tolist()):
        if p >= 0 and parts[b] != parts[p]:
            out.add(frozenset((parts[b], parts[p])))
    return out


def _segments_cross(o, e, A, B, C) -> np.ndarray:
    """Whether each segment ``o -> o + e`` crosses triangle ``(A, B, C)``
    (Moller-Trumbore; a segment in the triangle's plane does not count)."""
    e1, e2 = B - A, C - A
    p = np.cross(e, e2)
    det = np.einsum("ij,ij->i", e1, p)
    ok = np.abs(det) > 1e-18
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = o - A
    u = np.einsum("ij,ij->i", s, p) * inv
    q = np.cross(s, e1)
    v = np.einsum("ij,ij->i", e, q) * inv
    t = np.einsum("ij,ij->i", e2, q) * inv
    return ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t <= 1)


def intersecting_pairs(V, F, faces) -> np.ndarray:
    """(p, 2) pairs ``(f, g)``, ``f < g``, of the given faces that intersect
    each other (an exact test on the triangles).

    Two triangles that share no vertex intersect where one of the six edges
    crosses the other triangle; two that share one vertex where the edge of
    either opposite that vertex crosses the other (a fold at the vertex);
    two that share an edge are neighbours, never counted."""
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    faces = np.asarray(faces, dtype=np.int64)
    if len(faces) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    T = V[F[faces]]
    c = T.mean(axis=1)
    r = float(np.linalg.norm(T - c[:, None], axis=2).max())
    cand = np.array(sorted(cKDTree(c).query_pairs(2.0 * r + 1e-12)), dtype=np.int64).reshape(-1, 2)
    if not len(cand):
        return np.zeros((0, 2), dtype=np.int64)
    same = F[faces[cand[:, 0]]][:, :, None] == F[faces[cand[:, 1]]][:, None, :]  # (p, 3, 3)
    shared = same.sum(axis=(1, 2))
    cand, same, shared = cand[shared < 2], same[shared < 2], shared[shared < 2]
    Ta, Tb = T[cand[:, 0]], T[cand[:, 1]]
    # an edge i -> i+1 of a triangle is tested unless it holds the shared vertex
    at_a = same.any(axis=2)  # (p, 3): vertex i of the first face is shared
    at_b = same.any(axis=1)
    hit = np.zeros(len(cand), dtype=bool)
    for X, Y, at in ((Ta, Tb, at_a), (Tb, Ta, at_b)):
        for i in range(3):
            j = (i + 1) % 3
            test = (shared == 0) | ~(at[:, i] | at[:, j])
            o = X[:, i]
            hit |= test & _segments_cross(o, X[:, j] - o, Y[:, 0], Y[:, 1], Y[:, 2])
    pairs = np.sort(faces[cand[hit]], axis=1)
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]


def self_intersection_report(V, F, rig: Rig, selected, *, regions=None) -> dict:
    """Where the body ``(V, F)`` passes through itself.

    Parameters
    ----------
    V, F : the posed body.
    rig : Rig
    selected : (m,) bool
        the faces MeshLab's test selects.
    regions : (m,) int, optional
        :func:`face_regions` (computed when not given).

    Returns
    -------
    dict
        ``faces`` (selected), ``joint_contact_faces``, ``pass_through_faces``,
        ``unpaired_faces`` (selected, but no crossing partner found by the
        exact test); ``joint_contact`` and ``pass_through``: lists of
        ``{"bones": [a, b], "parts": [p, q], "faces": n, "at": [x, y, z]}``
        (the two regions' bones and body parts, the faces' mean
        centroid, metres), the most faces first.
    """
    selected = np.asarray(selected, dtype=bool)
    if regions is None:
        regions = face_regions(rig, F)
    parts = body_parts(rig)
    joints = part_joints(rig, parts)
    idx = np.flatnonzero(selected)
    pairs = intersecting_pairs(V, F, idx)
    centroids = np.asarray(V, dtype=np.float64)[np.asarray(F, dtype=np.int64)[idx]].mean(axis=1)
    where = {int(f): centroids[i] for i, f in enumerate(idx)}
    groups: dict = {}
    for f, g in pairs.tolist():
        a, b = sorted((int(regions[f]), int(regions[g])))
        joint = parts[a] == parts[b] or frozenset((parts[a], parts[b])) in joints
        groups.setdefault((joint, a, b), set()).update((f, g))
    out: dict = {"faces": int(len(idx)), "joint_contact": [], "pass_through": []}
    seen: dict[bool, set] = {True: set(), False: set()}
    for (joint, a, b), fs in sorted(groups.items(), key=lambda kv: (-len(kv[1]), kv[0])):
        seen[joint].update(fs)
        at = np.mean([where[f] for f in sorted(fs)], axis=0)
        out["joint_contact" if joint else "pass_through"].append(
            {
                "bones": [rig.labels[a], rig.labels[b]],
                "parts": [parts[a], parts[b]],
                "faces": len(fs),
                "at": [round(float(x), 4) for x in at],
            }
        )
    out["pass_through_faces"] = len(seen[False])
    out["joint_contact_faces"] = len(seen[True] - seen[False])
    out["unpaired_faces"] = int(len(idx)) - len(seen[True] | seen[False])
    return out


def posed_body_checks(V_rest, V_posed, F, *, closed: bool | None = None) -> dict:
    """What a posed body keeps of its A-pose body: closed, two-manifold and
    oriented (the same triangles: ``closed``, where the caller checked it
    once for all frames, else checked here), no collapsed triangle (the
    smallest area over the A-pose's), the volume change."""
    V_posed = np.asarray(V_posed, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    if not np.isfinite(V_posed).all():
        raise BadMeshError("posed body: has non-finite vertices")
    if closed is None:
        topo = mesh_topology(V_posed, F)
        closed = bool(topo["closed"] and topo["two_manifold"] and topo["oriented"])

    def areas(X):
        a = X[F[:, 1]] - X[F[:, 0]]
        b = X[F[:, 2]] - X[F[:, 0]]
        return 0.5 * np.linalg.norm(np.cross(a, b), axis=1)

    a0 = areas(np.asarray(V_rest, dtype=np.float64))
    ratio = areas(V_posed) / np.maximum(a0, 1e-30)
    v0 = signed_volume(V_rest, F)
    return {
        "closed": bool(closed),
        "min_area_ratio": round(float(ratio.min()), 6),
        "volume_change": round(float(signed_volume(V_posed, F) / v0 - 1.0), 6),
    }


def pose_displacement_mm(V_rest, V_posed, root_transform) -> np.ndarray:
    """(n,) each vertex's distance (mm) from where the root's transform
    alone (the body's place and heading) takes its A-pose place: how far
    the pose, not the walk or the turn, moved it."""
    T = np.asarray(root_transform, dtype=np.float64)
    carried = np.asarray(V_rest, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]
    return 1000.0 * np.linalg.norm(np.asarray(V_posed, dtype=np.float64) - carried, axis=1)


def summarise_self_intersections(reports, times) -> dict:
    """Over frames: how many have a joint contact and a pass-through, and
    for each pair of bones that passes through, the frames it does (first,
    last, count), its most faces and where (at its worst frame)."""
    out: dict = {
        "frames": len(reports),
        "frames_with_joint_contact": sum(1 for r in reports if r["joint_contact_faces"]),
        "frames_with_pass_through": sum(1 for r in reports if r["pass_through_faces"]),
        "max_faces": max((r["faces"] for r in reports), default=0),
        "max_pass_through_faces": max((r["pass_through_faces"] for r in reports), default=0),
    }
    for kind in ("joint_contact", "pass_through"):
        rows: dict = {}
        for i, (r, t) in enumerate(zip(reports, times)):
            for g in r[kind]:
                key = tuple(g["bones"])
                row = rows.setdefault(
                    key,
                    {"bones": list(key), "parts": g["parts"], "first_frame": i, "first_time": float(t), "frames": 0},
                )
                row.update(last_frame=i, last_time=float(t), frames=row["frames"] + 1)
                if g["faces"] > row.get("max_faces", 0):
                    row.update(max_faces=g["faces"], at=g["at"], worst_frame=i)
        out[kind] = sorted(rows.values(), key=lambda r: (-r["max_faces"], r["bones"]))
    return out


def posed_frames(V, F, rig: Rig, motion: Motion, times, *, method: str = "dqs", self_intersections=None) -> list:
    """The body ``(V, F)`` at each of ``times`` of ``motion``.

    Parameters
    ----------
    self_intersections : callable (V, F) -> (m,) bool, optional
        the self-intersection test (MeshLab's, outside this room); where
        given, each frame carries :func:`self_intersection_report`.

    Returns
    -------
    list of dict
        ``time``, ``V`` (n, 3), ``quality`` (:func:`pose_displacement_mm`),
        ``transforms`` (b, 4, 4), :func:`posed_body_checks`'s facts and
        ``self_intersections``.
    """
    check_rig_fits(V, rig)
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    topo = mesh_topology(V, F)
    closed = bool(topo["closed"] and topo["two_manifold"] and topo["oriented"])
    regions = face_regions(rig, F)
    root = int(np.flatnonzero(rig.parents < 0)[0])
    times = np.atleast_1d(np.asarray(times, dtype=np.float64))
    out = []
    for t, (R, p) in zip(times.tolist(), sample_motion(motion, rig, times)):
        T = skinning_transforms(rig, R, p)
        X = skin(V, rig.vertex_bones, rig.vertex_weights, T, method)
        frame = {"time": t, "V": X, "quality": pose_displacement_mm(V, X, T[root]), "transforms": T}
        frame.update(posed_body_checks(V, X, F, closed=closed))
        if self_intersections is not None:
            frame["self_intersections"] = self_intersection_report(X, F, rig, self_intersections(X, F), regions=regions)
        out.append(frame)
    return out
