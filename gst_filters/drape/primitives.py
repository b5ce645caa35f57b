"""Small analytic inputs for the drape: a revolved body and an A-line skirt.

Used by the tests, the benchmark and as a self-contained demonstration of
the drape (no body model, no pattern library needed): a closed body of
revolution with a waist above wider hips, and a two-panel skirt (front and
back trapezoids, two side seams) placed around it with open seams.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import PchipInterpolator

from gst_filters.drape.placed import PlacedPattern

__all__ = ["revolved_body", "skirt_pattern"]

_PROFILE_Z = np.array([0.0, 0.04, 0.3, 0.55, 0.75, 0.95, 1.1, 1.2])
_PROFILE_R = np.array([0.0, 0.06, 0.11, 0.15, 0.17, 0.13, 0.09, 0.0])


def revolved_body(n_rings: int = 100, n_around: int = 80):
    """A closed, outward-oriented surface of revolution about the z axis
    (waist r = 13 cm at z = 0.95 m, hips r = 17 cm at z = 0.75 m), standing on
    z = 0.

    Returns
    -------
    V : (n, 3) float64, F : (m, 3) int64
    """
    prof = PchipInterpolator(_PROFILE_Z, _PROFILE_R)
    z = np.linspace(0.0, 1.2, n_rings + 2)[1:-1]
    r = prof(z)
    th = 2 * np.pi * np.arange(n_around) / n_around
    ring = np.stack([np.outer(r, np.cos(th)).ravel(), np.outer(r, np.sin(th)).ravel(), np.repeat(z, n_around)], axis=1)
    V = np.concatenate([[[0, 0, 0.0]], ring, [[0, 0, 1.2]]])
    idx = 1 + np.arange(n_rings * n_around).reshape(n_rings, n_around)
    nxt = np.roll(idx, -1, axis=1)
    a, b, c, d = idx[:-1], nxt[:-1], nxt[1:], idx[1:]
    quads = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    bottom = np.stack([np.zeros(n_around, int), nxt[0], idx[0]], axis=1)
    top_id = len(V) - 1
    top = np.stack([np.full(n_around, top_id), idx[-1], nxt[-1]], axis=1)
    F = np.concatenate([bottom, quads, top]).astype(np.int64)
    return V, F


def skirt_pattern(
    nu: int = 25,
    nv: int = 20,
    top_width: float = 0.44,
    bottom_width: float = 0.75,
    length: float = 0.40,
    top_z: float = 0.97,
    gap_angle: float = 0.3,
) -> PlacedPattern:
    """Two trapezoid panels (front, back), ``nu x nv`` vertices each, sewn by
    two side seams; placed on cones around the z axis with each side seam
    open by ``gap_angle`` radians.

    Parameters
    ----------
    top_width, bottom_width : float
        panel widths at the waist and hem (m); circumference is twice that.
    length : float
        panel height (m).
    top_z : float
        height of the waist edge when placed (m).
    """
    j = np.arange(nv)
    depth = length * j / (nv - 1)  # from the top edge
    w = top_width + (bottom_width - top_width) * depth / length
    i = np.arange(nu)
    frac = i / (nu - 1) - 0.5
    U = np.outer(w, frac)  # (nv, nu), u along the row
    Vv = np.repeat(-depth[:, None], nu, axis=1)
    rho = w / (np.pi - gap_angle)
    idx = np.arange(nv * nu).reshape(nv, nu)
    a, b, c, d = idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:], idx[:-1, :-1]
    # counter-clockwise in (u, v): normal e_u x e_v points away from the body
    Fp = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    uv, X, F, panel = [], [], [], []
    for k, theta0 in enumerate([1.5 * np.pi, 0.5 * np.pi]):  # front faces -y
        th = theta0 + U / rho[:, None]
        P = np.stack(
            [rho[:, None] * np.cos(th), rho[:, None] * np.sin(th), top_z - np.repeat(depth[:, None], nu, 1)], -1
        )
        uv.append(np.stack([U + k * (bottom_width + 0.1), Vv], -1).reshape(-1, 2))
        X.append(P.reshape(-1, 3))
        F.append(Fp + k * nv * nu)
        panel.append(np.full(nv * nu, k))
    n1 = nv * nu
    # front left edge (theta near pi) <-> back right edge; front right <-> back left
    seams = np.concatenate([np.stack([idx[:, 0], n1 + idx[:, -1]], 1), np.stack([idx[:, -1], n1 + idx[:, 0]], 1)])
    return PlacedPattern(
        rest_uv=np.concatenate(uv),
        placed=np.concatenate(X),
        faces=np.concatenate(F).astype(np.int64),
        panel=np.concatenate(panel).astype(np.int64),
        seam_pairs=seams.astype(np.int64),
        panel_names=["front", "back"],
        meta={
            "type": "skirt_test",
            "nu": nu,
            "nv": nv,
            "top_width": top_width,
            "bottom_width": bottom_width,
            "length": length,
        },
    )
