"""Fit measures of garment makers: ease and proportion (after Brouet et al.
2012, "Design preserving garment transfer").

A garment transferred to another body should keep its *fit* (how far it
stands off the body, region by region) and its *proportions* (where its
openings fall against the body's landmarks: a knee-length hem stays at the
knee).  Everything here is geometry on plain arrays, so it applies to any
standing body in the package's conventions (metres, z up, feet near z = 0,
facing -y, left at +x, A-pose; :mod:`gst_filters.bodies.measure`), of the
sample topology or any other.

Landmarks (:func:`body_landmarks`)
----------------------------------
Found on the body by horizontal slices (:func:`~gst_filters.bodies.measure.slice_loops`),
nothing taken from a vertex numbering or a rig; every height in cm above
the lowest vertex, every point ``(x, y, z)`` in cm with the same ``z``.

- ``bust_z``, ``waist_z``, ``hip_z``: :func:`~gst_filters.bodies.measure.measure_body`;
- ``crotch_z``: the highest slice below the hip where the torso has split
  into two leg loops (bisected to 1 mm);
- ``ankle_z``: the narrowest leg girth in ``[0.03 H, 0.15 H]``;
- ``knee_z``: 52 % of the way from the ankle up to the crotch.  The knee
  has no shape a slice finds on every body: the leg's girth narrows below
  the kneecap on the three sample bodies (5 cm under their rig's knee
  joint) but runs flat from the calf into the thigh on petite and tall
  Anny bodies; the leg-length fraction is the rig's knee joint on the
  sample bodies (0.520-0.521) and within 3 cm of it on Anny bodies of
  152-185 cm (0.48-0.55), and it follows a body whose legs are longer or
  shorter;
- ``armpit_z``: the highest slice above the bust where an arm is a loop of
  its own (bisected to 1 mm);
- ``wrist_z``: the narrowest arm girth between the hand (where the arm's
  slice first splits into palm and thumb) and the armpit;
- ``elbow_z``: the bend of the arm: the break point of the best continuous
  two-segment line through the arm loops' centres between wrist and
  armpit (in A-pose the forearm turns forward there, by 35 degrees on the
  sample bodies; within 1 cm of their rig's elbow joint); where the two
  segments are within 8 degrees of straight, the point 42 % of the way up
  from the wrist to the armpit (the bend's place on the sample bodies,
  0.41-0.43);
- ``neck_z``: the narrowest torso girth in ``[0.80 H, 0.90 H]``;
  ``neck_base_z``: the highest slice below it whose girth is 1.25 times the
  neck's (the side neck point, where a crew neckline sits);
- ``points``: the centres of the leg and arm loops at those heights (the
  limbs' axes) and of the torso, left (+x) and right.

A landmark a body has not got (a body without legs or arms) is None, and so
is everything that needs it.

Regions (:data:`REGIONS`, :func:`body_regions`)
-----------------------------------------------
Every body vertex is given one region.  The limbs are cut off first: an
arm is what lies lateral of its cut from the torso, the middle of the gap
between the torso's loop and the arm's in each slice from the hand to the
armpit (above the armpit the cut just below it, below the hand the cut at
the hand), between the crotch and the neck base; a leg is what else lies
below the crotch.  The arm is split at the elbow (the plane through the
elbow point across the upper arm's axis), the leg at the knee height.  The
torso is split in height bands at the mid-points between landmarks:

==============  =======================================================
``neck``        torso above the neck base (neck and head)
``shoulders``   torso from the armpit to the neck base
``bust``        torso from mid-way between waist and bust to the armpit
``waist``       torso between the mid-points hip-waist and waist-bust
``hip``         torso from the crotch (or the feet) to mid-way hip-waist
``thigh``       legs from the knee to the crotch
``lower_leg``   legs below the knee
``upper_arm``   arms from the root to the elbow
``forearm``     arms below the elbow (the hand included)
==============  =======================================================

Ease (:func:`vertex_ease`, :func:`ease_by_region`, :func:`ease_field`)
--------------------------------------------------
A garment vertex's ease is its signed distance to the body (positive
outside; :class:`~gst_filters.geometry.fit_metrics.SurfaceQuery`), and its
region is that of the body triangle nearest to it.  A region's ease is the
area-weighted mean over the garment vertices of that region (each vertex
weighted by a third of its triangles' area), in mm; None where the region
holds less than :data:`MIN_REGION_SHARE` of the garment's area.

Proportion (:func:`proportions`)
--------------------------------
The garment's openings are its boundary loops.  A loop whose centre is
nearest to an arm's axis (armpit - elbow - wrist) is a sleeve end (an
armhole of a sleeveless garment counts as a sleeve end at the arm's root);
of the others the highest is the neckline where it lies above the bust (a
skirt's waistband is none) and the lowest the hem (for a jumpsuit, the
lower of the two leg openings).  In cm:

- ``hem_z`` (the loop's mean height), ``hem_to_knee`` = hem - knee,
  ``hem_to_hip``, and ``hem_fraction``: 0 at the hip, 1 at the knee, 2 at
  the floor, piecewise linear (above the hip on the hip-knee scale,
  negative);
- ``sleeve_z`` (mean height of the sleeve ends), ``sleeve_to_elbow``: the
  distance along the arm's axis from the elbow to the sleeve end's centre,
  positive towards the shoulder, and ``sleeve_fraction``: 0 at the armpit,
  1 at the elbow, 2 at the wrist along the axis;
- ``neckline_z`` (the neckline's lowest point: its front depth),
  ``neckline_depth`` = neck base - neckline, and ``neckline_fraction``: 0 at
  the neck base, 1 at the bust.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull

from gst_filters.bodies.measure import measure_body, slice_loops
from gst_filters.errors import BadMeshError
from gst_filters.geometry.fit_metrics import SurfaceQuery
from gst_filters.geometry.mesh import face_areas, validate_mesh

__all__ = [
    "REGIONS",
    "MIN_REGION_SHARE",
    "LANDMARK_KEYS",
    "PROPORTION_KEYS",
    "body_landmarks",
    "body_regions",
    "FitBody",
    "vertex_ease",
    "ease_field",
    "ease_by_region",
    "ease_difference",
    "region_means",
    "boundary_loops",
    "garment_openings",
    "proportions",
]

#: the regions, in the order of their indices (:func:`body_regions`)
REGIONS = ("neck", "shoulders", "bust", "waist", "hip", "thigh", "lower_leg", "upper_arm", "forearm")
#: a region's ease is reported where it holds at least this share of the garment's area
MIN_REGION_SHARE = 0.02
#: the heights of :func:`body_landmarks` (cm above the lowest vertex)
LANDMARK_KEYS = (
    "bust_z",
    "waist_z",
    "hip_z",
    "crotch_z",
    "ankle_z",
    "knee_z",
    "armpit_z",
    "wrist_z",
    "elbow_z",
    "neck_z",
    "neck_base_z",
)
#: the numbers of :func:`proportions` (cm, or fractions)
PROPORTION_KEYS = (
    "hem_z",
    "hem_to_knee",
    "hem_to_hip",
    "hem_fraction",
    "sleeve_z",
    "sleeve_to_elbow",
    "sleeve_fraction",
    "neckline_z",
    "neckline_depth",
    "neckline_fraction",
)

#: slice step (m) of the searches for an extreme and of the arm's loops,
#: of the scans for a change (then bisected) and the bisection's tolerance
_STEP = 0.005
_SCAN = 0.01
_TOL = 0.001
#: loops smaller than this (m^2) are ignored (fingers, slivers)
_MIN_AREA = 1e-4
#: the knee: this fraction of the way from the ankle up to the crotch
_KNEE_FRACTION = 0.52
#: the elbow falls back to this fraction of the wrist-armpit span where the arm is straight
_ELBOW_FRACTION = 0.42
#: the least bend (degrees) taken for an elbow
_MIN_BEND = 8.0
#: leg loops have their centre within this many hip half-widths of the middle
_LEG_REACH = 1.6
#: neck base: the girth this many times the neck's
_NECK_BASE_RATIO = 1.25


# --------------------------------------------------------------------------
# slices
# --------------------------------------------------------------------------
class _Slicer:
    """Horizontal slices of one body, each loop with its area, centre and girth."""

    def __init__(self, V, F) -> None:
        self.V, self.F = V, F
        self.z0 = float(V[:, 2].min())
        self.H = float(V[:, 2].max()) - self.z0
        self._cache: dict = {}

    def loops(self, z: float) -> list[dict]:
        """Outer loops of the slice at absolute height ``z``: ``area`` (m^2),
        ``c`` (centre, (2,)), ``girth`` (convex-hull perimeter, m), ``xmin``,
        ``xmax``; largest first."""
        key = round(float(z), 7)
        got = self._cache.get(key)
        if got is not None:
            return got
        P0, _, loop, area = slice_loops(self.V, self.F, z)
        out = []
        for lab in np.argsort(-area, kind="stable"):
            if area[lab] < _MIN_AREA:
                continue
            pts = P0[loop == lab]
            if len(pts) < 3:
                continue
            out.append(
                {
                    "area": float(area[lab]),
                    "c": pts.mean(axis=0),
                    "girth": float(ConvexHull(pts).area),
                    "xmin": float(pts[:, 0].min()),
                    "xmax": float(pts[:, 0].max()),
                }
            )
        self._cache[key] = out
        return out

    def legs(self, z: float, half_width: float):
        """The two leg loops (left, right) at ``z``, or None where the slice is
        not split into two loops inside ``half_width`` of the middle."""
        inner = [lp for lp in self.loops(z) if abs(lp["c"][0]) < half_width]
        if len(inner) < 2:
            return None
        a, b = inner[0], inner[1]
        if b["area"] < 0.25 * a["area"] or a["c"][0] * b["c"][0] >= 0:
            return None
        return (a, b) if a["c"][0] > 0 else (b, a)

    def arm(self, z: float, side: int):
        """The largest loop on ``side`` (+1 left, -1 right) other than the
        torso (the largest loop), and how many such loops there are."""
        lps = self.loops(z)
        if not lps:
            return None, 0
        torso = lps[0]
        own = [lp for lp in lps[1:] if min(side * lp["xmin"], side * lp["xmax"]) > max(0.0, side * torso["c"][0])]
        return (own[0] if own else None), len(own)

    def bisect(self, lo: float, hi: float, pred) -> float:
        """The height between ``lo`` (where ``pred`` holds) and ``hi`` (where
        it does not) at which it stops holding, to :data:`_TOL`."""
        while abs(hi - lo) > _TOL:
            mid = 0.5 * (lo + hi)
            if pred(mid):
                lo = mid
            else:
                hi = mid
        return lo


def _cm(x):
    return None if x is None else float(100.0 * x)


def _pt(c, z, z0):
    return [float(100.0 * c[0]), float(100.0 * c[1]), float(100.0 * (z - z0))]


# --------------------------------------------------------------------------
# landmarks
# --------------------------------------------------------------------------
def _leg_landmarks(s: _Slicer, hip_z: float, half_width: float) -> dict:
    """crotch, ankle and knee (absolute heights, m) and the legs' axis points."""
    out: dict = {k: None for k in ("crotch", "ankle", "knee")}
    out["points"] = {}
    z, zlo = hip_z, s.z0 + 0.25 * s.H
    while z > zlo and s.legs(z, half_width) is None:
        z -= _SCAN
    if z <= zlo:
        return out
    crotch = s.bisect(z, z + _SCAN, lambda h: s.legs(h, half_width) is not None)
    out["crotch"] = crotch

    def girth(h):
        lg = s.legs(h, half_width)
        return np.inf if lg is None else 0.5 * (lg[0]["girth"] + lg[1]["girth"])

    ankle = _extreme(girth, s.z0 + 0.03 * s.H, s.z0 + 0.15 * s.H, low=True)
    if ankle is None:
        return out
    knee = ankle + _KNEE_FRACTION * (crotch - ankle)
    out.update(ankle=ankle, knee=knee)
    for name, h in (("crotch", crotch - 0.02), ("knee", knee), ("ankle", ankle)):
        lg = s.legs(h, half_width)
        if lg is not None:
            out["points"][f"{name}_left"] = _pt(lg[0]["c"], h, s.z0)
            out["points"][f"{name}_right"] = _pt(lg[1]["c"], h, s.z0)
    return out


def _extreme(f, lo: float, hi: float, *, low: bool):
    """The height in ``[lo, hi]`` where ``f`` is smallest (``low``) or
    largest, sampled every :data:`_STEP` and refined by a parabola through
    the best sample and its neighbours; None where ``f`` is nowhere finite
    (``f`` is infinite where what it measures is missing)."""
    zs = np.arange(lo, hi + 0.5 * _STEP, _STEP)
    if len(zs) < 3:
        return None
    vals = np.array([f(z) for z in zs], dtype=np.float64)
    ok = np.isfinite(vals)
    if not ok.any():
        return None
    score = np.where(ok, vals if low else -vals, np.inf)
    i = int(np.argmin(score))
    zi = float(zs[i])
    if 0 < i < len(zs) - 1 and ok[i - 1 : i + 2].all():
        s0, s1, s2 = score[i - 1], score[i], score[i + 1]
        den = s0 - 2 * s1 + s2
        if den > 0:
            zi += 0.5 * (s0 - s2) / den * _STEP
    return zi


def _arm_landmarks(s: _Slicer, bust_z: float, side: int) -> dict:
    """armpit, wrist and elbow of one arm (absolute heights, m), its axis
    points, and where it is cut from the torso: ``[z, x]`` pairs (cm, z
    above the lowest vertex, rising), from the hand to just below the armpit."""
    out: dict = {"armpit": None, "wrist": None, "elbow": None, "cut": None, "points": {}}
    if s.arm(bust_z, side)[0] is None:
        return out
    z, top = bust_z, s.z0 + 0.95 * s.H
    while z < top and s.arm(z, side)[0] is not None:
        z += _SCAN
    armpit = s.bisect(z - _SCAN, z, lambda h: s.arm(h, side)[0] is not None)
    # the arm's loops downward from the armpit to where the hand splits
    zs, cs, gs = [], [], []
    z = armpit - 0.01
    while z > s.z0 + 0.2 * s.H:
        lp, n = s.arm(z, side)
        if lp is None or n > 1:
            break
        zs.append(z)
        cs.append(lp["c"])
        gs.append(lp["girth"])
        z -= _STEP
    if len(zs) < 12:
        return out
    zs_a, cs_a, gs_a = np.array(zs), np.array(cs), np.array(gs)
    hand_top = zs_a[-1]
    # where the arm is a loop of its own, it is cut from the torso in the
    # middle of the gap between them; above the armpit at the gap just below it
    cut = []
    for h in zs_a:
        torso, arm = s.loops(h)[0], s.arm(h, side)[0]
        edge, inner = (torso["xmax"], arm["xmin"]) if side > 0 else (torso["xmin"], arm["xmax"])
        cut.append([float(100.0 * (h - s.z0)), float(50.0 * (edge + inner))])
    band = zs_a <= hand_top + 0.4 * (armpit - hand_top)
    wrist = float(zs_a[band][np.argmin(gs_a[band])])
    keep = (zs_a >= wrist) & (zs_a <= armpit - 0.02)
    elbow = _bend(zs_a[keep], cs_a[keep])
    if elbow is None:
        elbow = wrist + _ELBOW_FRACTION * (armpit - wrist)
    out.update(armpit=armpit, wrist=wrist, elbow=elbow, cut=cut[::-1])
    name = "left" if side > 0 else "right"
    for key, h in (("armpit", armpit - 0.01), ("elbow", elbow), ("wrist", wrist)):
        c = s.arm(h, side)[0]
        if c is not None:
            out["points"][f"{key}_{name}"] = _pt(c["c"], h, s.z0)
    return out


def _bend(z, c):
    """The break point of the best continuous two-segment line through the
    points ``(c_x, c_y)`` against ``z``, or None where the two segments are
    within :data:`_MIN_BEND` degrees of one line (or too few points)."""
    n = len(z)
    if n < 9:
        return None
    best = None
    for i in range(3, n - 3):
        zb = z[i]
        A = np.stack([np.ones(n), z - zb, np.maximum(0.0, z - zb)], axis=1)
        coef, *_ = np.linalg.lstsq(A, c, rcond=None)
        sse = float(((A @ coef - c) ** 2).sum())
        if best is None or sse < best[0]:
            best = (sse, zb, coef)
    _, zb, coef = best
    below = np.array([coef[1, 0], coef[1, 1], 1.0])
    above = np.array([coef[1, 0] + coef[2, 0], coef[1, 1] + coef[2, 1], 1.0])
    cosang = below @ above / (np.linalg.norm(below) * np.linalg.norm(above))
    if np.degrees(np.arccos(np.clip(cosang, -1.0, 1.0))) < _MIN_BEND:
        return None
    return float(zb)


def _neck_landmarks(s: _Slicer) -> dict:
    """neck and neck base (absolute heights, m)."""

    def girth(h):
        lps = s.loops(h)
        return lps[0]["girth"] if lps else np.inf

    neck = _extreme(girth, s.z0 + 0.80 * s.H, s.z0 + 0.90 * s.H, low=True)
    if neck is None:
        return {"neck": None, "neck_base": None}
    g0 = girth(neck)
    z, bottom = neck, s.z0 + 0.6 * s.H
    while z > bottom and girth(z) < _NECK_BASE_RATIO * g0:
        z -= _SCAN
    base = s.bisect(z + _SCAN, z, lambda h: girth(h) < _NECK_BASE_RATIO * g0) if z > bottom else None
    return {"neck": neck, "neck_base": base}


def body_landmarks(V_body, F_body, *, what: str = "body") -> dict:
    """Landmarks of a standing body (module notes).

    Parameters
    ----------
    V_body : (n, 3) float64
        metres, z up, facing -y, A-pose.
    F_body : (m, 3) int64
        closed, outward-oriented triangles.

    Returns
    -------
    dict
        ``height``, ``bust``, ``waist``, ``hip`` (cm, :func:`measure_body`),
        the heights :data:`LANDMARK_KEYS` (cm above the lowest vertex, None
        where the body has no such landmark), ``floor_z`` (the lowest
        vertex's z, cm), ``arm_cut`` ({"left": ..., "right": ...}: where each
        arm is cut from the torso, ``[z, x]`` pairs in cm from the hand to
        the armpit, or None), ``hip_half_width`` (cm) and ``points`` (name -> [x, y, z], cm,
        z above the lowest vertex: the centres of the limbs' loops at
        ``crotch``, ``knee``, ``ankle``, ``armpit``, ``elbow``, ``wrist``,
        ``_left`` and ``_right``, and of the torso at ``torso_crotch``,
        ``torso_hip``, ``torso_waist``, ``torso_bust``, ``torso_neck_base``).

    Raises
    ------
    BadMeshError
        a mesh that is not a standing figure (:func:`measure_body`).
    """
    V, F = validate_mesh(V_body, F_body, what)
    m = measure_body(V, F, what=what)
    s = _Slicer(V, F)
    z0 = s.z0
    out: dict = {k: float(m[k]) for k in ("height", "bust", "waist", "hip")}
    out.update({f"{k}_z": float(m[f"{k}_z"]) for k in ("bust", "waist", "hip")})
    hip_abs = z0 + m["hip_z"] / 100.0
    hip_loop = s.loops(hip_abs)[0]
    half = max(abs(hip_loop["xmin"]), abs(hip_loop["xmax"]))
    # the legs stand apart in A-pose (the ankles outside the hip's width);
    # the hands hang much further out
    legs = _leg_landmarks(s, hip_abs, _LEG_REACH * half)
    arms = {side: _arm_landmarks(s, z0 + m["bust_z"] / 100.0, side) for side in (1, -1)}
    neck = _neck_landmarks(s)

    def both(key):
        vals = [a[key] for a in arms.values() if a[key] is not None]
        return float(np.mean(vals)) if vals else None

    heights = {
        "crotch": legs["crotch"],
        "ankle": legs["ankle"],
        "knee": legs["knee"],
        "armpit": both("armpit"),
        "wrist": both("wrist"),
        "elbow": both("elbow"),
        "neck": neck["neck"],
        "neck_base": neck["neck_base"],
    }
    out.update({f"{k}_z": _cm(None if h is None else h - z0) for k, h in heights.items()})
    out["floor_z"] = float(100.0 * z0)
    out["hip_half_width"] = float(100.0 * half)
    out["arm_cut"] = {n: arms[side]["cut"] for n, side in (("left", 1), ("right", -1))}
    points = {**legs["points"], **arms[1]["points"], **arms[-1]["points"]}
    for key in ("crotch", "hip", "waist", "bust", "neck_base"):
        h = z0 + m[f"{key}_z"] / 100.0 if key in m else heights.get(key)
        if h is not None:
            lps = s.loops(h + (0.01 if key == "crotch" else 0.0))
            if lps:
                points[f"torso_{key}"] = _pt(lps[0]["c"], h, z0)
    out["points"] = points
    return out


# --------------------------------------------------------------------------
# regions
# --------------------------------------------------------------------------
def _lm(landmarks: dict, key: str):
    v = landmarks.get(key)
    return None if v is None else float(v)


def _arm_mask(x, z, landmarks: dict, name: str, side: int) -> np.ndarray:
    """Vertices (x, z in cm, z above the floor) of one arm: lateral of its cut
    from the torso (interpolated in height; above the armpit the cut just
    below it, below the hand the cut at the hand) and above the crotch."""
    cut = landmarks.get("arm_cut", {}).get(name)
    if not cut:
        return np.zeros(x.shape, dtype=bool)
    c = np.asarray(cut, dtype=np.float64)
    cx = np.interp(z, c[:, 0], c[:, 1])
    low = _lm(landmarks, "crotch_z") or 0.0
    top = _lm(landmarks, "neck_base_z") or float("inf")
    return (side * x > side * cx) & (z > low) & (z < top)


def _side_points(landmarks: dict, a: str, b: str, name: str):
    pts = landmarks.get("points", {})
    pa, pb = pts.get(f"{a}_{name}"), pts.get(f"{b}_{name}")
    return (None, None) if pa is None or pb is None else (np.asarray(pa), np.asarray(pb))


def body_regions(V_body, F_body, landmarks: dict | None = None) -> np.ndarray:
    """The region of every body vertex (module notes).

    Parameters
    ----------
    V_body, F_body : the body (metres).
    landmarks : dict, optional
        :func:`body_landmarks` of this body (computed where not given).

    Returns
    -------
    (n,) int64
        indices into :data:`REGIONS`.
    """
    V, F = validate_mesh(V_body, F_body, "body")
    L = body_landmarks(V, F) if landmarks is None else landmarks
    P = 100.0 * V
    P[:, 2] -= L["floor_z"]
    x, z = P[:, 0], P[:, 2]
    region = np.full(len(V), REGIONS.index("hip"), dtype=np.int64)
    bust, waist, hip = L["bust_z"], L["waist_z"], L["hip_z"]
    neck_base = _lm(L, "neck_base_z") or _lm(L, "neck_z") or float("inf")
    armpit = _lm(L, "armpit_z") or 0.5 * (bust + min(neck_base, L["height"]))
    for name, lo in (("waist", 0.5 * (hip + waist)), ("bust", 0.5 * (waist + bust)), ("shoulders", armpit)):
        region[z >= lo] = REGIONS.index(name)
    region[z >= neck_base] = REGIONS.index("neck")
    crotch, knee = _lm(L, "crotch_z"), _lm(L, "knee_z")
    if crotch is not None:
        leg = z < crotch
        region[leg] = REGIONS.index("thigh")
        if knee is not None:
            region[leg & (z < knee)] = REGIONS.index("lower_leg")
    for name, side in (("left", 1), ("right", -1)):
        arm = _arm_mask(x, z, L, name, side)
        region[arm] = REGIONS.index("upper_arm")
        pa, pe = _side_points(L, "armpit", "elbow", name)
        if pa is not None:
            fore = arm & ((P - pe) @ (pe - pa) > 0)
            region[fore] = REGIONS.index("forearm")
    return region


# --------------------------------------------------------------------------
# ease
# --------------------------------------------------------------------------
def _vertex_areas(V, F) -> np.ndarray:
    """A third of the area of each vertex's triangles (isolated vertices: 0)."""
    a = face_areas(V, F) / 3.0
    return np.bincount(F.reshape(-1), weights=np.repeat(a, 3), minlength=len(V))


class FitBody:
    """A body prepared for fit measures: its landmarks, regions and
    closest-point queries.

    Parameters
    ----------
    V_body, F_body : the body (metres, closed).
    landmarks : dict, optional
        :func:`body_landmarks` (computed where not given).
    query : SurfaceQuery, optional
        of this body, where one is at hand.
    what : str
        the body's name in messages.
    """

    def __init__(
        self, V_body, F_body, *, landmarks: dict | None = None, query: SurfaceQuery | None = None, what="body"
    ):
        self.V, self.F = validate_mesh(V_body, F_body, what)
        self.landmarks = body_landmarks(self.V, self.F, what=what) if landmarks is None else landmarks
        self.vertex_region = body_regions(self.V, self.F, self.landmarks)
        # a triangle's region: that of most of its corners (of its first where all differ)
        r = self.vertex_region[self.F]
        self.face_region = np.where(r[:, 1] == r[:, 2], r[:, 1], r[:, 0])
        self.query = SurfaceQuery(self.V, self.F, what=what) if query is None else query

    def vertex_ease(self, V_garment, *, signed_distance=None):
        """Per-vertex ease (signed distance to the body, m; ``signed_distance``
        where already known) and region index of a garment's vertices."""
        P = np.asarray(V_garment, dtype=np.float64).reshape(-1, 3)
        _, _, tri = self.query.closest(P)
        sd = self.query.signed_distance(P) if signed_distance is None else np.asarray(signed_distance, np.float64)
        return sd, self.face_region[tri]

    def ease_by_region(self, V_garment, F_garment, *, signed_distance=None) -> dict:
        """Ease per region (mm; :data:`REGIONS` -> float or None) of a garment."""
        V = np.asarray(V_garment, dtype=np.float64)
        sd, reg = self.vertex_ease(V, signed_distance=signed_distance)
        return region_means(sd, reg, _vertex_areas(V, np.asarray(F_garment, dtype=np.int64)))

    def proportions(self, V_garment, F_garment, *, loops=None) -> dict:
        """:func:`proportions` of a garment on this body."""
        return proportions(V_garment, F_garment, self.landmarks, loops=loops)


def region_means(ease, region, weights) -> dict:
    """Weighted mean of a per-vertex ease (m) in each region, in mm; None
    where the region's weight is below :data:`MIN_REGION_SHARE` of the total."""
    w = np.asarray(weights, dtype=np.float64)
    total = w.sum()
    sw = np.bincount(region, weights=w, minlength=len(REGIONS))
    se = np.bincount(region, weights=w * np.asarray(ease, dtype=np.float64), minlength=len(REGIONS))
    out = {}
    for i, name in enumerate(REGIONS):
        ok = total > 0 and sw[i] >= MIN_REGION_SHARE * total
        out[name] = float(1000.0 * se[i] / sw[i]) if ok else None
    return out


def ease_field(V_garment, body: FitBody, V_reference=None, reference_body: FitBody | None = None) -> dict:
    """The per-vertex field of a quality filter.

    Returns
    -------
    dict
        ``ease`` (k,) (m) and ``region`` (k,) of the garment on ``body``;
        with a reference garment of the same topology (on ``reference_body``,
        default ``body``) ``reference_ease`` and ``difference`` = ease -
        reference ease, else None.

    Raises
    ------
    BadMeshError
        a reference with another vertex count.
    """
    ease, region = body.vertex_ease(V_garment)
    out = {"ease": ease, "region": region, "reference_ease": None, "difference": None}
    if V_reference is not None:
        V_reference = np.asarray(V_reference, dtype=np.float64)
        if V_reference.shape != np.shape(V_garment):
            raise BadMeshError(
                f"per-vertex ease difference needs two versions of one garment: {np.shape(V_garment)[0]} vs "
                f"{V_reference.shape[0]} vertices"
            )
        ref, _ = (reference_body or body).vertex_ease(V_reference)
        out.update(reference_ease=ref, difference=ease - ref)
    return out


def vertex_ease(V_garment, V_body, F_body, *, landmarks: dict | None = None):
    """Per-vertex ease of a garment on a body: ``(ease (k,) m, region (k,) int)``
    (:meth:`FitBody.vertex_ease`)."""
    return FitBody(V_body, F_body, landmarks=landmarks).vertex_ease(V_garment)


def ease_by_region(V_garment, F_garment, V_body, F_body, landmarks: dict | None = None) -> dict:
    """Ease per region (mm) of a garment on a body (module notes;
    :meth:`FitBody.ease_by_region`)."""
    validate_mesh(V_garment, F_garment, "garment")
    return FitBody(V_body, F_body, landmarks=landmarks).ease_by_region(V_garment, F_garment)


def ease_difference(ease_a: dict, ease_b: dict) -> dict:
    """``ease_a - ease_b`` per region (None where either is None)."""
    return {r: None if ease_a.get(r) is None or ease_b.get(r) is None else ease_a[r] - ease_b[r] for r in REGIONS}


# --------------------------------------------------------------------------
# proportion
# --------------------------------------------------------------------------
def boundary_loops(F) -> list[np.ndarray]:
    """The open boundary of a triangle mesh as loops: a list of ``(k, 2)``
    int64 arrays of boundary edges (edges of one triangle), one per
    connected loop, ordered by their smallest vertex index."""
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    if len(F) == 0:
        return []
    e = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    n = np.int64(F.max()) + 1
    key, cnt = np.unique(e[:, 0] * n + e[:, 1], return_counts=True)
    one = key[cnt == 1]
    b = np.stack([one // n, one % n], axis=1)
    if len(b) == 0:
        return []
    verts, inv = np.unique(b, return_inverse=True)
    inv = inv.reshape(-1, 2)
    k = len(verts)
    A = sp.coo_matrix((np.ones(len(b)), (inv[:, 0], inv[:, 1])), shape=(k, k))
    _, lab = connected_components(A, directed=False)
    edge_lab = lab[inv[:, 0]]
    return [b[edge_lab == i] for i in range(lab.max() + 1)]


def _loop_facts(V, edges, floor_z: float) -> dict:
    """Centre (cm; the length-weighted mean of the edge midpoints, z above
    the floor), lowest and highest point (cm) and vertices of one loop."""
    a, b = V[edges[:, 0]], V[edges[:, 1]]
    w = np.linalg.norm(b - a, axis=1)
    mid = 0.5 * (a + b)
    c = (mid * w[:, None]).sum(axis=0) / w.sum() if w.sum() > 0 else mid.mean(axis=0)
    idx = np.unique(edges)
    c = 100.0 * c - np.array([0.0, 0.0, floor_z])
    zs = 100.0 * V[idx, 2] - floor_z
    return {"centre": c, "z": float(c[2]), "min_z": float(zs.min()), "max_z": float(zs.max()), "vertices": idx}


def _polylines(landmarks: dict) -> dict:
    """The body's axes from its landmark points: ``arm_left``, ``arm_right``
    (armpit, elbow, wrist), ``torso`` and the legs; each an (k, 3) array (cm)."""
    pts = landmarks.get("points", {})
    out = {}
    for name in ("left", "right"):
        arm = [pts[f"{k}_{name}"] for k in ("armpit", "elbow", "wrist") if f"{k}_{name}" in pts]
        if len(arm) == 3:
            out[f"arm_{name}"] = np.asarray(arm, dtype=np.float64)
        leg = [pts[f"{k}_{name}"] for k in ("crotch", "knee", "ankle") if f"{k}_{name}" in pts]
        if leg:
            out[f"leg_{name}"] = np.asarray(leg, dtype=np.float64)
    torso = [pts[k] for k in ("torso_crotch", "torso_hip", "torso_waist", "torso_bust", "torso_neck_base") if k in pts]
    if torso:
        out["torso"] = np.asarray(torso, dtype=np.float64)
    return out


def _project(p, line):
    """Distance from point ``p`` to polyline ``line`` (k, 3) and the position
    along it (segment index + fraction; unclamped before the first point
    and after the last)."""
    if len(line) == 1:
        return float(np.linalg.norm(p - line[0])), 0.0
    n = len(line) - 1
    best = (np.inf, 0.0)
    for i in range(n):
        a, d = line[i], line[i + 1] - line[i]
        t = float((p - a) @ d / max(float(d @ d), 1e-12))
        dist = float(np.linalg.norm(p - (a + min(max(t, 0.0), 1.0) * d)))
        pos = i + min(max(t, -np.inf if i == 0 else 0.0), np.inf if i == n - 1 else 1.0)
        if dist < best[0]:
            best = (dist, float(pos))
    return best


def garment_openings(V_garment, F_garment, landmarks: dict, *, loops=None) -> dict:
    """The garment's openings on a body (module notes): ``hem``, ``neckline``
    (loop facts or None), ``sleeves`` and ``other`` (lists of loop facts,
    each with ``arm`` = "left"/"right" for a sleeve end and ``along``:
    its position along the arm's axis, 0 armpit, 1 elbow, 2 wrist).
    ``loops``: :func:`boundary_loops` of ``F_garment`` where already known."""
    V = np.asarray(V_garment, dtype=np.float64)
    edges = boundary_loops(F_garment) if loops is None else loops
    loops = [_loop_facts(V, e, landmarks["floor_z"]) for e in edges]
    lines = _polylines(landmarks)
    sleeves, rest = [], []
    for lp in loops:
        near = {k: _project(lp["centre"], ln) for k, ln in lines.items()}
        key = min(near, key=lambda k: near[k][0]) if near else None
        if key is not None and key.startswith("arm_"):
            sleeves.append({**lp, "arm": key[4:], "along": near[key][1]})
        else:
            rest.append(lp)
    rest.sort(key=lambda lp: lp["z"])
    hem = neckline = None
    if rest and rest[-1]["z"] > landmarks["bust_z"]:
        neckline = rest[-1]
    if rest and rest[0] is not neckline:
        hem = rest[0]
    other = [lp for lp in rest if lp is not hem and lp is not neckline]
    return {"hem": hem, "neckline": neckline, "sleeves": sleeves, "other": other}


def _arm_offset(landmarks: dict, arm: str, along: float):
    """Distance (cm) along one arm's axis from the elbow to position ``along``
    (positive towards the shoulder)."""
    line = _polylines(landmarks)[f"arm_{arm}"]
    if along <= 1.0:
        return (1.0 - along) * float(np.linalg.norm(line[1] - line[0]))
    return -(along - 1.0) * float(np.linalg.norm(line[2] - line[1]))


def proportions(V_garment, F_garment, landmarks: dict, *, loops=None) -> dict:
    """Where a garment's openings fall against a body's landmarks (module
    notes): :data:`PROPORTION_KEYS` (cm or fractions; None where the garment
    has no such opening or the body no such landmark), ``sleeve_ends`` and
    ``openings`` (how many loops).  ``loops``: :func:`boundary_loops` of
    ``F_garment`` where already known (the same for every version of one
    garment)."""
    V, F = validate_mesh(V_garment, F_garment, "garment")
    op = garment_openings(V, F, landmarks, loops=loops)
    out: dict = {k: None for k in PROPORTION_KEYS}
    hip, knee = landmarks["hip_z"], _lm(landmarks, "knee_z")
    if op["hem"] is not None:
        h = op["hem"]["z"]
        out.update(hem_z=h, hem_to_hip=h - hip)
        if knee is not None:
            out["hem_to_knee"] = h - knee
            if hip > knee > 0:
                out["hem_fraction"] = (hip - h) / (hip - knee) if h >= knee else 1.0 + (knee - h) / knee
    if op["sleeves"]:
        sl = op["sleeves"]
        out["sleeve_z"] = float(np.mean([s["z"] for s in sl]))
        out["sleeve_fraction"] = float(np.mean([s["along"] for s in sl]))
        out["sleeve_to_elbow"] = float(np.mean([_arm_offset(landmarks, s["arm"], s["along"]) for s in sl]))
    base = _lm(landmarks, "neck_base_z")
    if op["neckline"] is not None:
        n = op["neckline"]["min_z"]
        out["neckline_z"] = n
        if base is not None:
            out["neckline_depth"] = base - n
            if base > landmarks["bust_z"]:
                out["neckline_fraction"] = (base - n) / (base - landmarks["bust_z"])
    out["sleeve_ends"] = len(op["sleeves"])
    out["openings"] = sum(1 for k in ("hem", "neckline") if op[k] is not None) + len(op["sleeves"]) + len(op["other"])
    return out
