"""What the patterns need to know about a body: landmarks, girth profiles,
the torso's cross-section ellipses and the arm axes.

All from horizontal slices of the mesh (:func:`~gst_filters.bodies.measure.slice_loops`),
so it works on any standing body in the package's conventions (metres,
z up, facing -y, A-pose), not only on the Anny samples.  Lengths in the
returned dict are in **cm**.

- ``armpit_z``: scanning up from the bust, the last height where the arms
  are loops of their own (separate from the torso);
- ``shoulder_z``: the lowest height above the armpit where the body's
  half-width falls below half its value just above the armpit (the top of
  the shoulders, where the slice becomes the neck);
- ``crotch_z``: scanning down from the hip, the first height where the slice
  is two leg loops;
- ``torso`` table (every cm of height): centre depth ``yc``, half-width
  ``a`` and half-depth ``b`` of the smallest axis-aligned ellipse (of the
  slice's own aspect ratio) that contains the torso loop, or both leg loops
  below the crotch; above the armpit ``a`` is capped at its value just
  under the armpit (the arms are not torso);
- ``girth`` table: the convex-hull perimeter of the same loops;
- ``leg`` table below the crotch: largest leg girth, leg centre |x|;
- ``arm_axis`` (left, right): a line fitted through the arm loops' centres
  between 3 and 14 cm below the armpit (the upper arm; a sleeve refits it
  over its own length), ``centroids``: those centres down to 40 cm (``root``: its point at the armpit
  height, ``dir``: unit vector down the arm), and ``arm_girth``: the largest
  upper-arm girth perpendicular to that axis (from the slice area).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull

from gst_filters.bodies.measure import measure_body, slice_loops
from gst_filters.errors import BadMeshError

__all__ = ["body_frame", "arm_axis_fit"]


def arm_axis_fit(centroids, armpit_z: float, drop: float) -> dict:
    """Line through the arm-slice centres from 3 cm to ``drop`` cm below the
    armpit (cm): ``root`` (its point at the armpit height), ``dir`` (unit,
    down the arm)."""
    C = np.asarray(centroids, dtype=np.float64)
    sel = C[:, 2] >= armpit_z - max(drop, 8.0)
    C = C[sel]
    kx, x0 = np.polyfit(C[:, 2] - armpit_z, C[:, 0], 1)
    ky, y0 = np.polyfit(C[:, 2] - armpit_z, C[:, 1], 1)
    d = -np.array([kx, ky, 1.0])
    d /= np.linalg.norm(d)
    return {"root": np.array([x0, y0, armpit_z]), "dir": d}


def _loops(V, F, z):
    P0, _, loop, area = slice_loops(V, F, z)
    return P0, loop, area


def _hull_perimeter(P):
    if len(P) < 3:
        return 0.0
    return float(ConvexHull(P).area)


#: scan step (m) of the landmark searches
_STEP = 0.005


def _big_loops(V, F, z, frac=0.3):
    """The slice at height ``z`` (m): its segment starts ``P0``, loop index
    and loop areas, and which loops are big (area >= ``frac`` of the
    largest: the torso, or both legs)."""
    P0, loop, area = _loops(V, F, z)
    if len(area) == 0:
        return P0, loop, area, np.zeros(0, bool)
    keep = area >= frac * area.max()
    return P0, loop, area, keep


def _half_width(V, F, z):
    """|x| extent (m) of the largest loop of the slice at height ``z``."""
    P0, loop, area, keep = _big_loops(V, F, z, frac=0.99)
    p = P0[keep[loop]]
    return np.abs(p[:, 0]).max() if len(p) else 0.0


def _find_armpit(V, F, z_bust, z_top, what):
    """Height (m): scanning up from the bust, the last where the two arms
    are loops of their own."""
    z = z_bust
    while z < z_top:
        _, _, area, keep = _big_loops(V, F, z)
        n_arm = int(((area > 2e-4) & ~keep).sum())
        if n_arm < 2:
            return z - _STEP
        z += _STEP
    raise BadMeshError(f"{what}: no armpit found above the bust (arms not in A-pose?)")


def _find_shoulder(V, F, armpit, z_top, what):
    """Height (m): the lowest above the armpit where the body's half-width
    falls below half its value 1 cm above the armpit."""
    w_ref = _half_width(V, F, armpit + 0.01)
    z = armpit + 0.01
    while z < z_top:
        if _half_width(V, F, z) < 0.5 * w_ref:
            return z
        z += _STEP
    raise BadMeshError(f"{what}: no shoulder line found")


def _find_crotch(V, F, z_hip, z_low, what):
    """Height (m): scanning down from the hip, the first where the slice is
    two leg loops."""
    z = z_hip
    while z > z_low:
        _, _, area, keep = _big_loops(V, F, z, frac=0.5)
        if keep.sum() >= 2:
            return z
        z -= _STEP
    raise BadMeshError(f"{what}: no crotch found below the hip")


def _slice_tables(V, F, z0, armpit, shoulder, crotch) -> dict:
    """The ``table`` of :func:`body_frame` (cm), one row a cm of height from
    the feet to 12 cm over the shoulder line: torso ellipse (``yc``, ``a``,
    ``b``), hull girth, and below the crotch the largest leg girth and the
    legs' mean centre |x|."""
    zs = np.arange(z0 + 0.01, shoulder + 0.12, 0.01)
    n = len(zs)
    yc = np.zeros(n)
    a = np.zeros(n)
    b = np.zeros(n)
    girth = np.zeros(n)
    leg_g = np.zeros(n)
    leg_x = np.zeros(n)
    for i, z in enumerate(zs):
        legs = z < crotch
        P0, loop, area, keep = _big_loops(V, F, z, frac=0.5 if legs else 0.3)
        if not keep.any():
            continue
        p = P0[keep[loop]]
        girth[i] = _hull_perimeter(p)
        y0, y1 = p[:, 1].min(), p[:, 1].max()
        c = 0.5 * (y0 + y1)
        ha = max(np.abs(p[:, 0]).max(), 1e-3)
        hb = max(0.5 * (y1 - y0), 1e-3)
        k = np.sqrt(((p[:, 0] / ha) ** 2 + ((p[:, 1] - c) / hb) ** 2).max())
        yc[i], a[i], b[i] = c, k * ha, k * hb
        if legs:
            ids = np.flatnonzero(keep)
            gs = [_hull_perimeter(P0[loop == j]) for j in ids]
            leg_g[i] = max(gs)
            leg_x[i] = np.mean([np.abs(P0[loop == j][:, 0].mean()) for j in ids])
    # cap the half-width above the armpit by its value just below it (the
    # ellipse must still contain the torso's depth: b is kept)
    below = zs <= armpit - 0.01
    if below.any():
        a_cap = a[below][-1]
        above = zs > armpit - 0.01
        a[above] = np.minimum(a[above], a_cap)
    return {
        "z": 100.0 * (zs - z0),
        "yc": 100.0 * yc,
        "a": 100.0 * a,
        "b": 100.0 * b,
        "girth": 100.0 * girth,
        "leg_girth": 100.0 * leg_g,
        "leg_x": 100.0 * leg_x,
    }


def _arm_axes(V, F, z0, armpit, what):
    """``(axes, arm_girth)``: per side the fitted upper-arm axis with the
    arm-slice centres down to 40 cm under the armpit (cm), and the largest
    upper-arm girth (cm) perpendicular to the axis."""
    axes = {}
    arm_girths = []
    for side, sgn in (("left", 1.0), ("right", -1.0)):
        C = []
        A = []
        for z in np.arange(armpit - 0.03, armpit - 0.40, -0.01):
            P0, loop, area, keep = _big_loops(V, F, z)
            for j in np.flatnonzero(~keep & (area > 2e-4)):
                c = P0[loop == j].mean(axis=0)
                if np.sign(c[0]) == sgn:
                    C.append([c[0], c[1], z])
                    A.append(area[j])
        C = np.array(C)
        A = np.array(A)
        if len(C) < 14:
            raise BadMeshError(f"{what}: cannot find the {side} arm below the armpit")
        cent = np.column_stack([100.0 * C[:, 0], 100.0 * C[:, 1], 100.0 * (C[:, 2] - z0)])
        axes[side] = arm_axis_fit(cent, 100.0 * (armpit - z0), 14.0)
        axes[side]["centroids"] = cent
        # perpendicular area = horizontal area * |dz|; girth of a circle x 1.05
        Ap = A[:5] * abs(axes[side]["dir"][2])
        arm_girths.append(1.05 * 2 * np.pi * np.sqrt(Ap.max() / np.pi))
    return axes, 100.0 * max(arm_girths)


def body_frame(V, F, *, what: str = "body") -> dict:
    """Landmarks (cm), girth profiles, torso ellipses and arm axes of a body.

    Parameters
    ----------
    V : (n, 3) float64, metres, z up, facing -y, feet on (about) z = 0
    F : (m, 3) int64, closed, outward-oriented
    what : str
        the body's name in errors.

    Returns
    -------
    dict (lengths in cm; see the module notes)
        ``height``, ``bust``, ``waist``, ``hip`` and ``*_z`` (from
        :func:`measure_body`), ``armpit_z``, ``shoulder_z``, ``crotch_z``,
        ``shoulder_half_width``, ``neck_half_width``, ``arm_girth``,
        ``z0`` (lowest vertex, cm), ``table`` (dict of arrays over ``z``:
        ``z``, ``yc``, ``a``, ``b``, ``girth``, ``leg_girth``, ``leg_x``),
        ``arm_axis`` ({side: {``root`` (3,), ``dir`` (3,), ``centroids``
        (k, 3)}}, cm).

    Raises
    ------
    BadMeshError
        no armpit, shoulder line, crotch or arm found (not a standing
        A-pose body).
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    meas = measure_body(V, F, what=what)
    out = dict(meas)
    z0 = V[:, 2].min()
    H = V[:, 2].max() - z0
    out["z0"] = 100.0 * z0
    armpit = _find_armpit(V, F, z0 + meas["bust_z"] / 100.0, z0 + 0.9 * H, what)
    out["armpit_z"] = 100.0 * (armpit - z0)
    shoulder = _find_shoulder(V, F, armpit, z0 + H, what)
    out["shoulder_z"] = 100.0 * (shoulder - z0)
    out["shoulder_half_width"] = 100.0 * _half_width(V, F, shoulder - 0.04)
    out["neck_half_width"] = 100.0 * _half_width(V, F, shoulder + 0.03)
    crotch = _find_crotch(V, F, z0 + meas["hip_z"] / 100.0, z0 + 0.2 * H, what)
    out["crotch_z"] = 100.0 * (crotch - z0)
    out["table"] = _slice_tables(V, F, z0, armpit, shoulder, crotch)
    out["arm_axis"], out["arm_girth"] = _arm_axes(V, F, z0, armpit, what)
    return out
