"""Drafting a garment's panels from its style and the bodies' sizes.

Garment types: ``tshirt`` (short sleeves), ``dress`` (mid sleeves, one-piece
front and back), ``gown`` (short sleeves, bodice + long full skirt, waist
seam), ``jumpsuit`` (short sleeves, bodice + four trouser quarters).

Style parameters (:class:`Style`, cm unless said): ``length`` (T-shirt: hem
below the waist; dress: hem below the hip; gown and jumpsuit: hem height
above the floor), ``ease_bust``, ``ease_waist``, ``ease_hip`` (girth ease,
garment minus body), ``sleeve_length`` (from the underarm to the sleeve
hem), ``flare`` (skirt or trouser-leg hem width over its width at the hip,
minus 1), ``neckline_depth`` (front, below the neck side point),
``sleeve_ease`` (sleeve girth over the upper arm), ``crotch_drop``
(jumpsuits: the trousers' crotch point below the lowest body's crotch).
The sizes ``S`` are :func:`gst_filters.patterns.library.sizing`'s.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from gst_filters.errors import BadParameterError
from gst_filters.patterns.spec import Edge, Panel, Pattern, Seam, pattern_from_dict, pattern_to_dict

__all__ = ["GARMENT_TYPES", "Style", "make_pattern"]


GARMENT_TYPES = ("tshirt", "dress", "gown", "jumpsuit")


#: armhole bottom below the armpit (cm)
ARMHOLE_DROP = 5.5


#: how far (cm) the armhole's upper half scoops in from the shoulder point
ARMHOLE_SCOOP = 0.0


#: first control point of the armhole curve, as fractions of the armhole's
#: width (inwards from the underarm point) and height (up from it); (0.5, 0)
#: leaves the side seam square, so that front, back and the sleeve's two
#: underarm corners add up to about 360 degrees where they meet (a control
#: point higher up and further in, as (0.15, 0.25), makes that sum 524
#: degrees: a junction the sewn cloth can only take by stretching)
ARMHOLE_C1 = (0.5, 0.0)


#: if > 0, the armhole leaves the shoulder point square to the shoulder
#: line (its second control point this fraction of the armhole's height
#: away, square to the shoulder line) instead of straight down
ARMHOLE_SQUARE = 0.3


#: rise of the sleeve cap's first control point over the underarm corner,
#: as a fraction of the cap height (0: the cap leaves the underarm seam
#: square)
CAP_RISE = 0.0


#: crotch extension of each trouser quarter (cm): the centre seam curves
#: out by this much at the crotch and arrives there level, and the inseam
#: leaves the crotch point straight down, reaching the leg's own inner line
#: ``CROTCH_THIGH`` cm lower.  Each quarter's crotch corner is then about
#: 90 degrees, so the four that meet there add up to about 360 (a straight
#: centre seam meets the inseam at about 160 degrees: the four corners add
#: up to 654 and the crotch seams cannot close)
CROTCH_EXT = 2.5


CROTCH_THIGH = 15.0


#: the trousers' crotch point this far below the lowest body's crotch (cm),
#: the default of ``Style.crotch_drop``: with the extension, the cloth that
#: passes between the legs
CROTCH_DROP = 6.0


@dataclass(frozen=True)
class Style:
    """The parameters of a garment style (cm; see the module notes)."""

    garment_type: str
    length: float
    ease_bust: float = 10.0
    ease_waist: float = 12.0
    ease_hip: float = 8.0
    sleeve_length: float = 16.0
    flare: float = 0.0
    neckline_depth: float = 8.0
    sleeve_ease: float = 8.0
    crotch_drop: float = CROTCH_DROP


# ---------------------------------------------------------------------------
# drafting helpers
# ---------------------------------------------------------------------------
def _ease_at(v, S, st: Style):
    """Girth ease at pattern height v: bust above the bust line, hip below
    the hip line, linear in between through the waist."""
    vb, vw, vh = S["bust_z"], S["waist_z"], S["hip_z"]
    return np.interp(v, [vh, vw, vb], [st.ease_hip, st.ease_waist, st.ease_bust])


def _quarter(v, S, st):
    """Quarter girth (front or back half-panel width) at pattern height v."""
    g = np.interp(v, S["v"], S["girth"])
    return (g + _ease_at(v, S, st)) / 4.0


def _side_points(S, st, v_top, v_bot, skirt: bool):
    vs = np.unique(
        np.concatenate(
            [
                np.arange(v_top, v_bot, -3.0),
                [v_bot],
                [x for x in (S["bust_z"], S["waist_z"], S["hip_z"]) if v_bot < x < v_top],
            ]
        )
    )[::-1]
    u = np.array([_quarter(x, S, st) for x in vs])
    if skirt:
        vh = S["hip_v"]
        uh = _quarter(vh, S, st)
        below = vs < vh
        span = max(vh - v_bot, 1e-6)
        grow = uh * (1.0 + st.flare * (vh - vs) / span)
        u = np.where(below, np.maximum(np.maximum(u, uh), grow), u)
    return np.column_stack([u, vs])


def _mirror_edges(right, top, left_names):
    """Full CCW outline from a right half (bottom centre to top centre).

    ``right``: list of (name, kind, points) going up the u >= 0 side, the
    first starting on the hem; ``top``: the end point on u = 0.  The left
    half is the mirror, traversed downwards, named by ``left_names``.
    """
    edges = [Edge(n, k, np.asarray(p, float)) for n, k, p in right]
    ends = [e.points[0] for e in edges[1:]] + [np.asarray(top, float)]
    mirrored = []
    for e, end, ln in zip(edges[::-1], ends[::-1], left_names[::-1]):
        P = np.vstack([e.points, end[None]]) * [-1.0, 1.0]
        rev = P[::-1]
        mirrored.append(Edge(ln, e.kind, rev[:-1]))
    return edges, mirrored


def _cubic_len(p0, c1, c2, p1):
    t = np.linspace(0, 1, 401)[:, None]
    P = (1 - t) ** 3 * p0 + 3 * (1 - t) ** 2 * t * c1 + 3 * (1 - t) * t**2 * c2 + t**3 * p1
    return float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum())


def _armhole(S, st, underarm, shoulder, neck):
    """The armhole cubic of a bodice: ``(u_ap, c1, c2)``, the underarm
    point's u and the two control points (the curve runs from
    ``(u_ap, v_ap)`` to the shoulder point).

    The armhole leaves the side seam square (``ARMHOLE_C1``) and, with
    ``ARMHOLE_SQUARE``, the shoulder line square; where the bust line is
    above the armhole's bottom, the underarm point is widened until the
    bust keeps its width.
    """
    u_ap, v_ap = underarm
    u_sp, v_sp = shoulder
    u_np, v_np = neck
    target = _quarter(S["bust_z"], S, st)
    for _ in range(12):
        arm_c1 = [u_ap - ARMHOLE_C1[0] * (u_ap - u_sp), v_ap + ARMHOLE_C1[1] * (v_sp - v_ap)]
        arm_c2 = [u_sp - ARMHOLE_SCOOP, v_ap + 0.45 * (v_sp - v_ap)]
        if ARMHOLE_SQUARE > 0:
            sx, sy = u_np - u_sp, v_np - v_sp
            sl = math.hypot(sx, sy)
            hnd = ARMHOLE_SQUARE * (v_sp - v_ap)
            arm_c2 = [u_sp - hnd * sy / sl - ARMHOLE_SCOOP, v_sp + hnd * sx / sl]
        if S["bust_z"] <= v_ap:
            break
        cur = Edge("a", "cubic", np.array([[u_ap, v_ap], arm_c1, arm_c2])).dense([u_sp, v_sp])
        u_b = float(np.interp(S["bust_z"], cur[:, 1], cur[:, 0]))
        if u_b >= target - 1e-3:
            break
        u_ap += target - u_b
    return u_ap, arm_c1, arm_c2


def _bodice(S, st, v_hem, *, front: bool, split_hem: bool, skirt: bool, name: str):
    """Front or back bodice (or one-piece dress) panel, symmetric in u."""
    v_sp = S["shoulder_z"] - 1.5
    v_np = S["shoulder_z"] + 3.5
    # the armhole's bottom, 5.5 cm under the armpit (the arm and the torso
    # are 6 cm apart there: room for the clearance on both sides); loose
    # bodies (bust ease over 10 cm) get a deeper armhole
    v_ap = S["armpit_z"] - ARMHOLE_DROP - 0.15 * max(0.0, st.ease_bust - 10.0)
    u_sp = S["shoulder_half_width"] + 0.5
    u_np = S["neck_half_width"] + 2.0
    side = _side_points(S, st, v_ap, v_hem, skirt)[::-1]  # bottom -> top
    u_ap = side[-1, 0]
    depth = st.neckline_depth if front else 2.5
    u_ap, arm_c1, arm_c2 = _armhole(S, st, (u_ap, v_ap), (u_sp, v_sp), (u_np, v_np))
    side[-1, 0] = u_ap
    near, far = ("left", "right") if front else ("right", "left")
    right = []
    if split_hem:
        right.append((f"hem_{near}", "line", [[0.0, v_hem]]))
    right += [
        (f"side_{near}", "polyline", side[:-1].tolist()),
        (f"armhole_{near}", "cubic", [[u_ap, v_ap], arm_c1, arm_c2]),
        (f"shoulder_{near}", "line", [[u_sp, v_sp]]),
        (f"neck_{near}", "cubic", [[u_np, v_np], [u_np, v_np - 0.6 * depth], [0.55 * u_np, v_np - depth]]),
    ]
    top = [0.0, v_np - depth]
    names = [r[0].replace(near, far) for r in right]
    if split_hem:
        # the hem's left half starts at the mirrored hem corner
        edges, mirrored = _mirror_edges(right[1:], top, names[1:])
        hem_r = Edge(f"hem_{near}", "line", np.array([[0.0, v_hem]]))
        hem_l = Edge(f"hem_{far}", "line", np.array([[-side[0, 0], v_hem]]))
        all_edges = [hem_r] + edges + mirrored
        # hem_l runs from the left corner to the centre: put it first
        all_edges = [hem_l] + all_edges
    else:
        edges, mirrored = _mirror_edges(right, top, names)
        hem = Edge("hem", "line", np.array([[-side[0, 0], v_hem]]))
        all_edges = [hem] + edges + mirrored
    placement = {
        "kind": "torso",
        "facing": "front" if front else "back",
        "anchor_v": S["bust_z"],
        "landmark": "bust",
        "offset": 0.0,
        "clearance": 2.0,
    }
    arm_len = _cubic_len(np.array([u_ap, v_ap]), np.array(arm_c1), np.array(arm_c2), np.array([u_sp, v_sp]))
    return Panel(name, all_edges, placement), arm_len


def _sleeve(S, st, side: str, armhole_front: float, armhole_back: float, name: str):
    Wb = S["arm_girth"] + st.sleeve_ease
    x0 = Wb / 2.0
    L = st.sleeve_length
    target = 0.5 * (armhole_front + armhole_back)

    def cap_len(ch):
        return _cubic_len(
            np.array([x0, L]),
            np.array([0.6 * x0, L + CAP_RISE * ch]),
            np.array([0.35 * x0, L + ch]),
            np.array([0.0, L + ch]),
        )

    lo, hi = 0.5, 40.0
    if cap_len(hi) < target or cap_len(lo) > target:
        raise BadParameterError(
            f"sleeve {name}: cannot fit a cap of length {target:.1f} cm to a sleeve {Wb:.1f} cm wide"
        )
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if cap_len(mid) < target else (lo, mid)
    ch = 0.5 * (lo + hi)
    a_name, b_name = ("cap_back", "cap_front") if side == "left" else ("cap_front", "cap_back")
    edges = [
        Edge("hem", "line", np.array([[-x0, 0.0]])),
        Edge("underarm_a", "line", np.array([[x0, 0.0]])),
        Edge(a_name, "cubic", np.array([[x0, L], [0.6 * x0, L + CAP_RISE * ch], [0.35 * x0, L + ch]])),
        Edge(b_name, "cubic", np.array([[0.0, L + ch], [-0.35 * x0, L + ch], [-0.6 * x0, L + CAP_RISE * ch]])),
        Edge("underarm_b", "line", np.array([[-x0, L]])),
    ]
    placement = {"kind": "arm", "side": side, "anchor_v": L, "clearance": 2.0}
    return Panel(name, edges, placement)


def _trouser_front_left(S, st, v_top, v_hem):
    """Front-left trouser quarter: u from the centre front (0) to the side."""
    v_cr = S["crotch_v"] - st.crotch_drop
    vs_up = np.unique(np.concatenate([np.arange(v_top, v_cr, -3.0), [v_cr]]))[::-1]
    u_up = np.array([_quarter(x, S, st) for x in vs_up])
    e_leg = max(6.0, 0.6 * st.ease_hip)
    vs_leg = np.unique(np.concatenate([np.arange(v_cr - 3.0, v_hem, -3.0), [v_hem]]))[::-1]
    lg = np.interp(vs_leg, S["v"], S["leg_girth"])
    lx = np.interp(vs_leg, S["v"], S["leg_x"])
    span = max(v_cr - v_hem, 1e-6)
    w = (lg + e_leg) / 2.0 * (1.0 + st.flare * (v_cr - vs_leg) / span)
    # the leg's half-panel: from the inseam to the side
    u_in = np.maximum(1.0, lx - w / 2.0)
    u_out = np.maximum(u_in + w, 0.0)
    side = np.vstack(
        [np.column_stack([u_out[::-1], vs_leg[::-1]]), np.column_stack([np.maximum(u_up[::-1], 0.0), vs_up[::-1]])]
    )
    side[len(vs_leg) :, 0] = np.maximum(side[len(vs_leg) :, 0], 0.0)
    # make the crotch-level side at least as wide as the leg top
    side[len(vs_leg), 0] = max(side[len(vs_leg), 0], side[len(vs_leg) - 1, 0])
    u_w = side[-1, 0]
    # crotch extension: the inseam starts at u = -ext, straight down, and
    # joins the leg's inner line CROTCH_THIGH lower (a smoothstep blend,
    # level at both ends)
    ext = CROTCH_EXT
    thigh = min(CROTCH_THIGH, 0.8 * span)
    s_dn = np.clip((v_cr - vs_leg) / thigh, 0.0, 1.0)
    u_in = u_in + (-ext - u_in) * (1.0 - s_dn * s_dn * (3.0 - 2.0 * s_dn))
    inseam = np.column_stack([u_in, vs_leg])  # top -> bottom
    # the centre seam: straight down, then a quarter circle of radius ext
    # that arrives at the crotch point level
    th = np.linspace(0.0, 0.5 * np.pi, 7)[:-1]
    arc = np.column_stack([-ext + ext * np.cos(th), v_cr + ext - ext * np.sin(th)])
    edges = [
        Edge("hem", "line", np.array([[u_in[-1], v_hem]])),
        Edge("side", "polyline", side[:-1]),
        Edge("waist", "line", np.array([[u_w, v_top]])),
        Edge("centre", "polyline", np.vstack([[0.0, v_top], arc])),
        Edge("inseam", "polyline", np.vstack([[-ext, v_cr], inseam[:-1]])),
    ]
    return edges


def _mirror_panel_edges(edges):
    """Mirror a closed CCW outline in u (stays CCW), same edge names."""
    ends = [edges[(i + 1) % len(edges)].points[0] for i in range(len(edges))]
    out = []
    for e, end in zip(edges[::-1], ends[::-1]):
        P = np.vstack([e.points, end[None]]) * [-1.0, 1.0]
        out.append(Edge(e.name, e.kind, P[::-1][:-1]))
    return out


# ---------------------------------------------------------------------------
# garments
# ---------------------------------------------------------------------------
def make_pattern(name: str, style: Style, S: dict) -> Pattern:
    """Draft a pattern of a style for the sizing ``S``.

    Parameters
    ----------
    name : str
        the pattern's name (and ``parameters["style"]``).
    style : Style
    S : dict
        the drafting sizes, :func:`sizing` of the bodies to fit.

    Returns
    -------
    Pattern
        validated (round-tripped through :func:`pattern_from_dict`):
        front, back and two sleeves, then the gown's skirt or the
        jumpsuit's trouser quarters.

    Raises
    ------
    BadParameterError
        an unknown garment type, or a sleeve cap that cannot fit its armhole.
    """
    if style.garment_type not in GARMENT_TYPES:
        raise BadParameterError(
            f"style {name}: garment type {style.garment_type!r} unknown; valid: {', '.join(GARMENT_TYPES)}"
        )
    gt = style.garment_type
    panels, seams = _bodice_and_sleeves(S, style)
    if gt == "gown":
        more, more_seams = _skirt(S, style)
        panels += more
        seams += more_seams
    if gt == "jumpsuit":
        more, more_seams = _trousers(S, style)
        panels += more
        seams += more_seams
    params = {"style": name, **asdict(style)}
    pat = Pattern(name=name, panels=panels, seams=seams, garment_type=gt, parameters=params)
    # validate through the public spec (catches any drafting error)
    return pattern_from_dict(pattern_to_dict(pat), source=f"library style {name}")


def _bodice_and_sleeves(S, style):
    """Front, back and the two sleeves, and their seams: ``(panels, seams)``.

    The bodice ends at the hem (T-shirt, dress) or at the waist, where the
    gown's skirt or the jumpsuit's trousers are sewn on (the jumpsuit's
    waist in two halves, one a trouser quarter)."""
    gt = style.garment_type
    if gt == "tshirt":
        hem = dict(v_hem=S["waist_z"] - style.length, split_hem=False, skirt=False)
    elif gt == "dress":
        hem = dict(v_hem=S["hip_z"] - style.length, split_hem=False, skirt=True)
    elif gt == "gown":
        hem = dict(v_hem=S["waist_z"], split_hem=False, skirt=False)
    else:
        hem = dict(v_hem=S["waist_z"], split_hem=True, skirt=False)
    front, arm_f = _bodice(S, style, front=True, name="front", **hem)
    back, arm_b = _bodice(S, style, front=False, name="back", **hem)
    panels = [front, back]
    seams = []
    for sd in ("left", "right"):
        seams += [
            Seam(("front", f"shoulder_{sd}"), ("back", f"shoulder_{sd}")),
            Seam(("front", f"side_{sd}"), ("back", f"side_{sd}")),
        ]
    for sd in ("left", "right"):
        panels.append(_sleeve(S, style, sd, arm_f, arm_b, f"sleeve_{sd}"))
        seams += [
            Seam((f"sleeve_{sd}", "cap_front"), ("front", f"armhole_{sd}")),
            Seam((f"sleeve_{sd}", "cap_back"), ("back", f"armhole_{sd}")),
            Seam((f"sleeve_{sd}", "underarm_a"), (f"sleeve_{sd}", "underarm_b")),
        ]
    return panels, seams


def _skirt(S, style):
    """The gown's skirt, front and back from the waist to the hem:
    ``(panels, seams)``."""
    v_w = S["waist_z"]
    v_hem = style.length
    side = _side_points(S, style, v_w, v_hem, skirt=True)[::-1]
    panels = []
    for nm, facing in (("skirt_front", "front"), ("skirt_back", "back")):
        near, far = ("left", "right") if facing == "front" else ("right", "left")
        right = [(f"side_{near}", "polyline", side[:-1].tolist())]
        edges, mirrored = _mirror_edges(right, [side[-1, 0], v_w], [f"side_{far}"])
        # outline: hem, side (up), waist (right->left), side (down)
        hem = Edge("hem", "line", np.array([[-side[0, 0], v_hem]]))
        waist = Edge("waist", "line", np.array([side[-1]]))
        m = mirrored[0]
        m = Edge(m.name, m.kind, np.vstack([[-side[-1, 0], v_w], m.points[1:]]))
        panel_edges = [hem, edges[0], waist, m]
        panels.append(
            Panel(
                nm,
                panel_edges,
                {
                    "kind": "torso",
                    "facing": facing,
                    "anchor_v": S["bust_z"],
                    "landmark": "bust",
                    "offset": 0.0,
                    "clearance": 2.0,
                },
            )
        )
    seams = [
        Seam(("front", "hem"), ("skirt_front", "waist")),
        Seam(("back", "hem"), ("skirt_back", "waist")),
        Seam(("skirt_front", "side_left"), ("skirt_back", "side_left")),
        Seam(("skirt_front", "side_right"), ("skirt_back", "side_right")),
    ]
    return panels, seams


def _trousers(S, style):
    """The jumpsuit's four trouser quarters from the waist to the hem:
    ``(panels, seams)``."""
    v_w = S["waist_z"]
    fl = _trouser_front_left(S, style, v_w, style.length)
    fr = _mirror_panel_edges(fl)
    quarters = {
        "trousers_front_left": (fl, "front"),
        "trousers_front_right": (fr, "front"),
        "trousers_back_left": (fr, "back"),
        "trousers_back_right": (fl, "back"),
    }
    panels = []
    for nm, (edges, facing) in quarters.items():
        # left and right quarters' crotch points start 1 cm either side
        # of the centre line (their waists CROTCH_EXT further out)
        au = -(1.0 + CROTCH_EXT) if nm.endswith("front_left") or nm.endswith("back_right") else 1.0 + CROTCH_EXT
        panels.append(
            Panel(
                nm,
                [Edge(e.name, e.kind, e.points.copy()) for e in edges],
                {
                    "kind": "torso",
                    "facing": facing,
                    "anchor_u": au,
                    "anchor_v": S["bust_z"],
                    "landmark": "bust",
                    "offset": 0.0,
                    "clearance": 2.0,
                },
            )
        )
    seams = []
    for sd in ("left", "right"):
        seams += [
            Seam(("front", f"hem_{sd}"), (f"trousers_front_{sd}", "waist")),
            Seam(("back", f"hem_{sd}"), (f"trousers_back_{sd}", "waist")),
            Seam((f"trousers_front_{sd}", "side"), (f"trousers_back_{sd}", "side")),
            Seam((f"trousers_front_{sd}", "inseam"), (f"trousers_back_{sd}", "inseam")),
        ]
    seams += [
        Seam(("trousers_front_left", "centre"), ("trousers_front_right", "centre")),
        Seam(("trousers_back_left", "centre"), ("trousers_back_right", "centre")),
    ]
    return panels, seams
