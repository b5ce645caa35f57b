"""Place a pattern's panels around a body.

:func:`place_pattern` triangulates the pattern
(:func:`~gst_filters.patterns.panel_mesh.mesh_pattern`), wraps each panel
around the body and returns the :class:`~gst_filters.drape.placed.PlacedPattern`
that the drape consumes.

Placement (the ``placement`` object of each panel, see docs/patterns.md):

- ``torso``: the panel is wrapped on a generalised cylinder around the
  body's vertical axis: at each height, the torso's cross-section ellipse
  (:func:`~gst_filters.patterns.frame.body_frame`) grown by the
  clearance, or a circle of the given ``radius``.  The panel's u = 0 maps
  onto the ``facing`` direction (front: -y, back: +y, left: +x, right: -x,
  or an angle in degrees from +x) (or u = ``anchor_u``, when given), u runs counter-clockwise seen from
  above (to the right seen from outside), v maps to height: the pattern
  line ``v = anchor_v`` goes to the body's ``landmark`` height plus
  ``offset``.  Where the panel is wider than half the ellipse (a flared
  skirt), the ellipse at that height is scaled up to fit it, so front and
  back panels never overlap.  Around the armpit (the ellipse contains the
  torso, so it is wider than the torso there and would run through the
  arm root) the front (back) panel keeps the ellipse only up to the plane
  one clearance in front of (behind) the arm (:func:`_arm_band`, from the
  body's slices) and goes on straight along x on that plane, the arc length
  kept; this is blended in as the arm's inner edge comes near the ellipse
  (``ARM_RAMP``).  The sleeves are slid clear of the ellipse placement
  and ``FLAP_GAP`` clear of those straight parts.
- ``arm``: the panel is wrapped on a tube around the arm's axis: u = 0 on
  top of the arm, u running to the right seen from outside, v up the arm
  (towards the shoulder), the tube's circumference the panel's width at
  each v (never less than the arm plus clearance; constant above
  ``anchor_v``, the sleeve cap).  The tube slides down the arm from the
  armpit until the sleeve is 1.5 cm clear of the placed torso panels.

Then every panel vertex closer to the body than a quarter of the
clearance (or inside it) is pushed out to half the clearance, moving
along the panel's own normal (a move within the panel's plane would fold
it) towards the side away from the body (the vertices sandwiched between
the arm and the torso are the usual case), the displacement being spread
over its neighbours (:mod:`gst_filters.patterns.push_out`); the result is
checked (no vertex inside the body).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from gst_filters.bodies.measure import slice_loops
from gst_filters.drape.placed import PlacedPattern
from gst_filters.errors import BadMeshError, BadParameterError
from gst_filters.geometry.mesh import validate_mesh
from gst_filters.patterns.frame import arm_axis_fit, body_frame
from gst_filters.patterns.panel_mesh import COARSE_VERTICES, PatternMesh, add_coarse_levels, mesh_pattern
from gst_filters.patterns.push_out import push_out
from gst_filters.patterns.spec import FACINGS, Pattern

__all__ = ["place_pattern", "check_arm_placement", "ARM_PLACEMENTS"]


# ---------------------------------------------------------------------------
# placement
# ---------------------------------------------------------------------------
def _width_profile(uv, h, centred: bool):
    """Per-vertex extent of its panel at its height: max |u| (centred) or
    the full width (max u - min u), over a +-h band."""
    v = uv[:, 1]
    b = np.floor((v - v.min()) / h).astype(np.int64)
    nb = b.max() + 3
    if centred:
        m = np.zeros(nb)
        np.maximum.at(m, b + 1, np.abs(uv[:, 0]))
        m = np.maximum(np.maximum(m[:-2], m[1:-1]), m[2:])
        return m[b]
    lo = np.full(nb, np.inf)
    hi = np.full(nb, -np.inf)
    np.minimum.at(lo, b + 1, uv[:, 0])
    np.maximum.at(hi, b + 1, uv[:, 0])
    lo = np.minimum(np.minimum(lo[:-2], lo[1:-1]), lo[2:])
    hi = np.maximum(np.maximum(hi[:-2], hi[1:-1]), hi[2:])
    return (hi - lo)[b]


def _ellipse_arc_table(a, b, n=2048):
    t = np.linspace(0.0, 2 * np.pi, n + 1)
    ds = np.hypot(a * np.sin(t), b * np.cos(t))
    s = np.concatenate([[0.0], np.cumsum(0.5 * (ds[1:] + ds[:-1]) * (t[1] - t[0]))])
    return t, s


# the flap in front of / behind the arm is blended in from where the arm's
# inner edge comes within ARM_RAMP[0] clearances of the ellipse, over
# ARM_RAMP[1] clearances
ARM_RAMP = (2.0, 2.0)
# the sleeves start at least this far (cm) from the flaps
FLAP_GAP = 1.0


def _arm_band(body_V, body_F, frame, clearance):
    """Where the arms (and, above the armpit, the arm roots) lie next to the
    torso, per cm of height (cm): ``z``, ``x_in`` (|x| of the arm's inner
    edge, per side) and its depth range ``y0``/``y1`` (per side), from the
    body's horizontal slices between 15 cm under the armpit and the top of
    the torso table.  Below the armpit the arm is every slice loop but the
    torso; above it, the part of the slice wider than the torso just under
    the armpit (where there is none, over the shoulder: the torso's half-width
    and its centre depth).  NaN where a side has no arm below the armpit."""
    T = frame["table"]
    z0 = frame["z0"]
    ap = frame["armpit_z"]
    zs = np.arange(np.floor(ap - 15.0), T["z"][-1] + 0.5, 1.0)
    x_t = float(np.interp(ap - 1.0, T["z"], T["a"]))  # fallback: the ellipse
    out = {"z": zs}
    for key in ("x_in", "y0", "y1"):
        out[key] = np.full((len(zs), 2), np.nan)
    xt_ref = None
    for i, z in enumerate(zs):
        P0, P1, loop, area = slice_loops(body_V, body_F, (z + z0) / 100.0)
        if len(area) == 0:
            continue
        # densify the segments (2 mm) so that thin x windows are sampled
        L = np.linalg.norm(P1 - P0, axis=1)
        k = np.maximum(1, np.ceil(L / 0.002).astype(np.int64))
        rep = np.repeat(np.arange(len(P0)), k)
        f = (np.arange(k.sum()) - np.repeat(np.cumsum(k) - k, k)) / np.repeat(k, k)
        Q = 100.0 * (P0[rep] + f[:, None] * (P1 - P0)[rep])
        lq = loop[rep]
        big = int(np.argmax(area))
        lim = (xt_ref if xt_ref is not None else x_t) + 0.3
        if z < ap:
            tor = Q[lq == big]
            xt_ref = float(np.abs(tor[:, 0]).max())
            arm = Q[(lq != big) & (area[lq] > 2.0e-4)]
        else:
            arm = Q[np.abs(Q[:, 0]) > lim]
        for j, sgn in enumerate((1.0, -1.0)):
            q = arm[arm[:, 0] * sgn > 0]
            if len(q) == 0:
                if z >= ap:  # over the shoulder: nothing beside the torso
                    out["x_in"][i, j] = lim
                    out["y0"][i, j] = out["y1"][i, j] = np.interp(z, T["z"], T["yc"])
                continue
            xi = np.abs(q[:, 0])
            near = xi < xi.min() + 6.0 + 2.0 * clearance
            out["x_in"][i, j] = xi.min()
            out["y0"][i, j] = q[near, 1].min()
            out["y1"][i, j] = q[near, 1].max()
    return out


def _place_torso(uv, pl, frame, h, band=None):
    """(n, 3) cm positions of a torso panel."""
    T = frame["table"]
    lm = pl["landmark"]
    zl = 0.0 if lm == "floor" else frame[f"{lm}_z"]
    z = zl + pl["offset"] + (uv[:, 1] - pl["anchor_v"]) + frame["z0"]
    facing = pl["facing"]
    th_c = math.radians(FACINGS[facing] if isinstance(facing, str) else float(facing))
    c = pl["clearance"]
    zt = T["z"] + frame["z0"]
    if pl.get("radius"):
        a = np.full(len(uv), pl["radius"])
        b = a.copy()
        yc = np.zeros(len(uv))
        scale = np.ones(len(uv))
    else:
        # running max over +-3 cm of the ellipse, then interpolation
        A = T["a"].copy()
        Bb = T["b"].copy()
        for arr in (A, Bb):
            arr[:] = np.maximum.reduce([np.roll(arr, k) for k in range(-3, 4)])
        a = np.interp(z, zt, A) + c
        b = np.interp(z, zt, Bb) + c
        yc = np.interp(z, zt, T["yc"])
        w = _width_profile(uv - [pl.get("anchor_u", 0.0), 0.0], h, centred=True)
        # quarter perimeter (Ramanujan) must hold the panel's half-extent
        q = 0.25 * np.pi * (3 * (a + b) - np.sqrt((3 * a + b) * (a + 3 * b)))
        scale = np.maximum(1.0, 1.02 * w / q)
        a = a * scale
        b = b * scale
    # arc length -> eccentric angle, per height level (1 cm groups)
    theta = np.empty(len(uv))
    key = np.round(np.column_stack([a, b]), 1)
    uniq, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    for k, (ak, bk) in enumerate(uniq):
        sel = inv == k
        t, s = _ellipse_arc_table(ak, bk)
        # arc length measured from the facing angle
        s0 = np.interp(th_c % (2 * np.pi), t, s)
        L = s[-1]
        target = (s0 + uv[sel, 0] - pl.get("anchor_u", 0.0)) % L
        theta[sel] = np.interp(target, s, t)
    x = a * np.cos(theta)
    y = yc + b * np.sin(theta)
    if band is not None and facing in ("front", "back"):
        x, y = _clear_arms(
            uv[:, 0] - pl.get("anchor_u", 0.0), z - frame["z0"], x, y, a, b, yc, th_c, c, band, front=facing == "front"
        )
    return np.column_stack([x, y, z])


def _clear_arms(r, z, x, y, a, b, yc, th_c, c, band, *, front):
    """Keep a front (back) panel in front of (behind) the arms: where an arm
    comes near the panel's ellipse (``ARM_RAMP``), the part of the ellipse
    behind the plane ``y = arm front - c`` (in front of ``arm back + c``) is
    replaced by a straight continuation along x on that plane (the arc
    length from the facing direction is kept: no stretch), blended in over
    the heights where the arm approaches."""
    zb = band["z"]
    x_out, y_out = x.copy(), y.copy()
    for j, sgn in enumerate((1.0, -1.0)):
        yl = band["y0"][:, j] - c if front else band["y1"][:, j] + c
        yl = np.clip(np.nan_to_num(yl, nan=50.0 if front else -50.0), -50.0, 50.0)
        xi = np.nan_to_num(band["x_in"][:, j], nan=1e3)
        # smooth over height: the most demanding plane within +-2 cm, then
        # a +-2 cm running mean
        red = np.minimum if front else np.maximum
        yl = red.reduce([np.roll(yl, k) for k in range(-2, 3)])
        yl = np.mean([np.roll(yl, k) for k in range(-2, 3)], axis=0)
        # on this side of the panel only (the sign of the arc from facing)
        side = (r > 0) == ((sgn > 0) == front)
        sel = side & (z >= zb[0] + 3) & (z <= zb[-1] - 3)
        if not sel.any():
            continue
        yv = np.interp(z[sel], zb, yl)
        xiv = np.interp(z[sel], zb, xi)
        av, bv, ycv = a[sel], b[sel], yc[sel]
        w = np.clip((av + ARM_RAMP[0] * c - xiv) / (ARM_RAMP[1] * c), 0.0, 1.0)
        q = np.clip((yv - ycv) / bv, -0.95, 0.95)
        th = np.arcsin(q)  # on the +x side
        if sgn < 0:
            th = np.pi - th
        # arc from the facing angle to the cut angle (numerically, per vertex)
        tt = np.linspace(0.0, 1.0, 65)[None, :]
        d_th = th - th_c
        d_th = (d_th + np.pi) % (2 * np.pi) - np.pi
        T = th_c + tt * d_th[:, None]
        ds = np.hypot(av[:, None] * np.sin(T), bv[:, None] * np.cos(T))
        s_cut = np.abs(d_th) * np.trapezoid(ds, dx=1.0 / 64, axis=1)
        ra = np.abs(r[sel])
        flap = ra > s_cut
        xc = av * np.cos(th)
        yc_ = ycv + bv * np.sin(th)
        xf = np.where(flap, xc + sgn * (ra - s_cut), x[sel])
        yf = np.where(flap, yc_, y[sel])
        x_out[sel] = (1.0 - w) * x[sel] + w * xf
        y_out[sel] = (1.0 - w) * y[sel] + w * yf
    return x_out, y_out


#: how a sleeve is placed round its arm (:func:`place_pattern`)
ARM_PLACEMENTS = ("axis", "centreline")


def check_arm_placement(value) -> str:
    """``value`` if it is one of :data:`ARM_PLACEMENTS`, else one error line."""
    if value not in ARM_PLACEMENTS:
        raise BadParameterError(f"arm placement must be one of {', '.join(ARM_PLACEMENTS)}, got {value!r}")
    return value


def _place_arm(uv, pl, frame, h, torso_inside, arm_placement="axis"):
    ax = frame["arm_axis"][pl["side"]]
    cents = np.asarray(ax["centroids"], dtype=np.float64)
    # refit the axis over the arm length the sleeve covers (45 deg down)
    reach = 3.0 + 0.75 * float(pl["anchor_v"] - uv[:, 1].min())
    ax = arm_axis_fit(cents, frame["armpit_z"], reach)
    d = np.asarray(ax["dir"], dtype=np.float64)
    R = np.asarray(ax["root"], dtype=np.float64) + [0.0, 0.0, frame["z0"]]
    ez = np.array([0.0, 0.0, 1.0])
    n_top = ez - ez.dot(d) * d
    n_top /= np.linalg.norm(n_top)
    e_u = np.cross(-d, n_top)
    c = pl["clearance"]
    r_min = frame["arm_girth"] / (2 * np.pi) + c
    if pl.get("radius"):
        r = np.full(len(uv), pl["radius"])
    else:
        W = _width_profile(uv, h, centred=False)
        # 3 % short of closing: the underarm edges start apart, not coincident
        r = np.maximum(1.03 * W / (2 * np.pi), r_min)
        cap = uv[:, 1] > pl["anchor_v"]
        at = np.abs(uv[:, 1] - pl["anchor_v"]) <= h
        r_cap = r[at].max() if at.any() else r_min
        r[cap] = r_cap
    theta = uv[:, 0] / r
    C = cents[np.argsort(cents[:, 2])] + [0.0, 0.0, frame["z0"]]

    def centre(t):
        c = R[None] + t[:, None] * d[None]
        if arm_placement == "axis":
            return c
        # "centreline": each ring about the arm's own slice centre at its
        # height (moved across the fitted line only, so that the rings keep
        # their spacing along it), where the slices reach
        z = c[:, 2]
        off = np.stack(
            [np.interp(z, C[:, 2], C[:, 0]) - c[:, 0], np.interp(z, C[:, 2], C[:, 1]) - c[:, 1], np.zeros_like(z)],
            axis=1,
        )
        off -= (off @ d)[:, None] * d[None]
        within = (z >= C[0, 2]) & (z <= C[-1, 2])
        return c + np.where(within[:, None], off, 0.0)

    def pos(t0):
        t = t0 + (pl["anchor_v"] - uv[:, 1])
        return centre(t) + r[:, None] * (np.cos(theta)[:, None] * n_top + np.sin(theta)[:, None] * e_u)

    t0 = 0.0
    for _ in range(120):
        P = pos(t0)
        if not torso_inside(P, c).any():
            return P
        t0 += 0.5
    raise BadMeshError(f"arm panel cannot be placed clear of the torso (side {pl['side']})")


def _torso_inside_fn(frame, torso_points, clearance):
    """Inside test against the placed torso panels: a point is inside when
    its normalised radius in the torso ellipse of its height (grown by the
    clearance) is under the largest one of the torso-panel vertices of that
    height, plus 1.5 cm."""
    T = frame["table"]
    zt = T["z"] + frame["z0"]

    def rho(P):
        a = np.interp(P[:, 2], zt, T["a"]) + clearance
        b = np.interp(P[:, 2], zt, T["b"]) + clearance
        yc = np.interp(P[:, 2], zt, T["yc"])
        return np.sqrt((P[:, 0] / a) ** 2 + ((P[:, 1] - yc) / b) ** 2), np.minimum(a, b)

    if len(torso_points):
        zb = np.floor(torso_points[:, 2]).astype(np.int64)
        lo = zb.min()
        r, _ = rho(torso_points)
        rmax = np.zeros(zb.max() - lo + 3)
        np.maximum.at(rmax, zb - lo + 1, r)
        rmax = np.maximum(np.maximum(rmax[:-2], rmax[1:-1]), rmax[2:])
    else:
        lo, rmax = 0, np.zeros(1)

    def inside(P, c):
        r, m = rho(P)
        k = np.clip(np.floor(P[:, 2]).astype(np.int64) - lo, 0, len(rmax) - 1)
        inb = (P[:, 2] >= lo) & (P[:, 2] < lo + len(rmax))
        lim = np.where(inb, np.maximum(rmax[k], 1.0), 1.0) + 1.5 / m
        return (r < lim) & (P[:, 2] < zt[-1])

    return inside


def place_pattern(
    pattern: Pattern,
    body_V,
    body_F,
    edge_length_m: float = 0.015,
    *,
    frame: dict | None = None,
    mesh: PatternMesh | None = None,
    what: str = "body",
    coarse_vertices: int = COARSE_VERTICES,
    arm_placement: str = "axis",
) -> PlacedPattern:
    """Triangulate a pattern and place it around a body.

    Parameters
    ----------
    pattern : Pattern
    body_V : (nb, 3) float64, metres (z up, facing -y)
    body_F : (mb, 3) int64, closed, outward-oriented
    edge_length_m : float
        target edge length of the triangulation, metres.
    frame : dict, optional
        a precomputed :func:`body_frame` of this body (cm).
    mesh : PatternMesh, optional
        a precomputed triangulation (``edge_length_m`` and
        ``coarse_vertices`` are then ignored: its own ``coarse`` chain, if
        any, is placed).
    coarse_vertices : int
        the coarse start's smallest level (:func:`add_coarse_levels`; 0:
        no coarse levels).  Each level is placed on the body too, as
        ``coarse`` of the result; a level whose placement fails is dropped
        (``meta["coarse_placement_failed"]``) and the drape starts from the
        finer one.
    arm_placement : {"axis", "centreline"}
        a sleeve is a tube round a straight line fitted to its arm's slice
        centres (``axis``), or each of its rings is centred on the arm's own
        slice centre at its height (``centreline``: the arm is not
        straight, and a straight tube starts with vertices inside it near
        its hem; docs/patterns.md).

    Returns
    -------
    PlacedPattern
        rest and placed positions (m), faces (outward normals), panels,
        seam pairs (in order along each seam) and ``meta`` (the pattern, the
        edge length, triangle quality, the placement's distances to the
        body; docs/patterns.md).

    Raises
    ------
    BadMeshError
        a vertex still inside the body after the push-out.
    """
    check_arm_placement(arm_placement)
    body_V, body_F = validate_mesh(body_V, body_F, what)
    if frame is None:
        frame = body_frame(body_V, body_F, what=what)
    if mesh is None:
        mesh = add_coarse_levels(pattern, mesh_pattern(pattern, 100.0 * float(edge_length_m)), coarse_vertices)
    P = _wrap_panels(pattern, mesh, body_V, body_F, frame, arm_placement) / 100.0  # cm -> m
    clearance = min(p.placement["clearance"] for p in pattern.panels) / 100.0
    P, sd, moved, inside0, crossing = push_out(P, mesh.faces, body_V, body_F, clearance)
    if (sd < 0).any():
        raise BadMeshError(
            f"pattern {pattern.name}: {int((sd < 0).sum())} vertices remain inside {what} after placement"
        )
    meta = _placement_meta(pattern, mesh, sd, moved, inside0, crossing, arm_placement)
    coarse = (
        None
        if mesh.coarse is None
        else _place_coarse(pattern, body_V, body_F, frame, mesh.coarse, what, arm_placement, meta)
    )
    return PlacedPattern(
        rest_uv=mesh.uv / 100.0,
        placed=P,
        faces=mesh.faces.copy(),
        panel=mesh.panel.copy(),
        seam_pairs=mesh.seam_pairs.copy(),
        panel_names=list(mesh.panel_names),
        meta=meta,
        coarse=coarse,
    )


def _wrap_panels(pattern, mesh, body_V, body_F, frame, arm_placement):
    """Every panel wrapped around the body (cm): the torso panels first, then
    the sleeves clear of them."""
    h = mesh.edge_length_cm
    P, P_ell, torso = _place_torso_panels(pattern, mesh, body_V, body_F, frame, h)
    inside = _sleeve_obstacle(pattern, frame, P, P_ell, torso)
    for pi, p in enumerate(pattern.panels):
        if p.placement["kind"] == "arm":
            sel = mesh.panel == pi
            P[sel] = _place_arm(mesh.uv[sel], p.placement, frame, h, inside, arm_placement)
    return P


def _place_coarse(pattern, body_V, body_F, frame, coarse_mesh, what, arm_placement, meta):
    """The coarse levels placed (:func:`place_pattern` of ``coarse_mesh``),
    or None with ``meta["coarse_placement_failed"]`` saying why."""
    try:
        return place_pattern(
            pattern, body_V, body_F, frame=frame, mesh=coarse_mesh, what=what, arm_placement=arm_placement
        )
    except BadMeshError as exc:
        meta["coarse_placement_failed"] = f"{len(coarse_mesh.uv)} vertices: {exc}"
        return None


def _place_torso_panels(pattern, mesh, body_V, body_F, frame, h):
    """The torso panels placed (cm): ``(P, P_ell, torso)``, ``P`` (n, 3)
    with the flaps in front of and behind the arms, ``P_ell`` on their
    ellipses only, ``torso`` (n,) bool their vertices (the other rows 0)."""
    P = np.zeros((len(mesh.uv), 3))
    torso = np.zeros(len(mesh.uv), dtype=bool)
    P_ell = np.zeros_like(P)
    band = None
    for pi, p in enumerate(pattern.panels):
        if p.placement["kind"] == "torso":
            sel = mesh.panel == pi
            if band is None and not p.placement.get("radius"):
                band = _arm_band(body_V, body_F, frame, p.placement["clearance"])
            P_ell[sel] = _place_torso(mesh.uv[sel], p.placement, frame, h)
            P[sel] = P_ell[sel] if band is None else _place_torso(mesh.uv[sel], p.placement, frame, h, band)
            torso |= sel
    return P, P_ell, torso


def _sleeve_obstacle(pattern, frame, P, P_ell, torso):
    """``inside(Q, c)``: what a sleeve must be clear of, the placed torso
    panels (:func:`_torso_inside_fn`) and ``FLAP_GAP`` around the parts of
    them moved off their ellipses (in front of and behind the arms)."""
    cmin = min(p.placement["clearance"] for p in pattern.panels)
    ell_inside = _torso_inside_fn(frame, P_ell[torso], cmin)
    flap = torso & (np.linalg.norm(P - P_ell, axis=1) > 0.1)
    if not flap.any():
        return ell_inside
    tree = cKDTree(P[flap])

    def inside(Q, c):
        return ell_inside(Q, c) | (tree.query(Q)[0] < FLAP_GAP)

    return inside


def _placement_meta(pattern, mesh, sd, moved, inside0, crossing, arm_placement) -> dict:
    """The ``meta`` of a placed pattern (:func:`place_pattern`)."""
    seams = []
    row = 0
    for s in pattern.seams:
        k = len(mesh.edge_vertices[s.a])
        seams.append({"a": list(s.a), "b": list(s.b), "rows": [row, row + k]})
        row += k
    return {
        "pattern": pattern.name,
        "garment_type": pattern.garment_type,
        "parameters": pattern.parameters,
        "edge_length_m": mesh.edge_length_cm / 100.0,
        "quality": mesh.quality,
        "placement_min_distance_m": float(sd.min()),
        "placement_pushed_vertices": int(moved),
        "placement_inside_before_push": {
            n: int(inside0[mesh.panel == i].sum()) for i, n in enumerate(mesh.panel_names)
        },
        "placement_crossing_edges": {
            n: int((mesh.panel[crossing[:, 0]] == i).sum()) for i, n in enumerate(mesh.panel_names)
        },
        "seams": seams,
        "arm_placement": arm_placement,
    }
