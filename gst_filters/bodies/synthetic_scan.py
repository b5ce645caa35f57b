"""A scan-like mesh made from a body, to test and show :mod:`register`.

A real scan differs from a body of the package in every way
:func:`~gst_filters.bodies.scan.normalise_scan` undoes: another topology
(the caller re-meshes the body first, e.g. with pymeshlab's isotropic
re-meshing: this room does not use pymeshlab), holes where the scanner did
not see, stray pieces, another unit, another up axis and an arbitrary
position.  :func:`make_scan` adds all of these to a body's arrays.
"""

from __future__ import annotations

import numpy as np

from gst_filters.errors import BadParameterError
from gst_filters.geometry.mesh import face_areas, validate_mesh

__all__ = ["box", "default_hole_centres", "make_scan"]

#: the metres of each unit a scan may be written in
_UNIT_SCALE = {"m": 1.0, "cm": 100.0, "mm": 1000.0}


def box(lo, hi):
    """A closed, outward-oriented box: 8 vertices, 12 triangles."""
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    c = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=np.float64)
    V = lo + c * (hi - lo)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    F = np.array([t for a, b, c_, d in quads for t in ((a, b, c_), (a, c_, d))], dtype=np.int64)
    return V, F


def default_hole_centres(V) -> np.ndarray:
    """Four places a scanner misses, on a body in the package's conventions
    (z up, feet on z = 0, facing -y): the crown of the head, the sole of the
    left foot, the upper back, the right side of the waist."""
    V = np.asarray(V, dtype=np.float64)
    H = float(V[:, 2].max())
    crown = V[np.argmax(V[:, 2])]
    foot = V[V[:, 0] > 0]
    sole = foot[np.argmin(foot[:, 2] + 0.01 * np.abs(foot[:, 1] - np.median(foot[:, 1])))]
    band = V[np.abs(V[:, 2] - 0.72 * H) < 0.01 * H]
    back = band[np.argmax(band[:, 1])]
    waist = V[(np.abs(V[:, 2] - 0.6 * H) < 0.01 * H) & (np.abs(V[:, 0]) < 0.2)]
    side = waist[np.argmin(waist[:, 0])]
    return np.stack([crown, sole, back, side])


def make_scan(
    V,
    F,
    *,
    hole_centres=None,
    hole_radius: float = 0.035,
    units: str = "mm",
    up: str = "y",
    offset=(0.4, -0.25, 1.2),
):
    """A scan-like mesh of a body.

    Parameters
    ----------
    V : (n, 3) float, F : (m, 3) int
        a body in the package's conventions (metres, z up, facing -y),
        already in the topology the scan should have.
    hole_centres : (k, 3) float, optional
        where to cut holes (default :func:`default_hole_centres`); every
        triangle with a vertex within ``hole_radius`` (metres) of a centre
        is removed.
    units : {"m", "cm", "mm"}
        the unit of the result.
    up : {"z", "y"}
        the up axis of the result; y up faces +z: ``(x, y, z) -> (x, z, -y)``.
    offset : (3,) float
        added to the result, in metres (in the result's axes).

    Returns
    -------
    V2 : (n2, 3) float64, F2 : (m2, 3) int64
        the body with holes, then two stray pieces: a 3 cm speck 0.3 m
        beside the left knee and a 4 cm box inside the chest (an inner
        shell).
    facts : dict
        ``holes`` (k), ``stray_components`` (2), ``stray_area_share``
        (their share of the total area), ``body_vertices`` (the body's
        vertices come first in V2).
    """
    V, F = validate_mesh(V, F, "body")
    if units not in _UNIT_SCALE:
        raise BadParameterError(f"synthetic scan: units {units!r}: expected one of {', '.join(_UNIT_SCALE)}")
    if up not in ("z", "y"):
        raise BadParameterError(f"synthetic scan: up axis {up!r}: expected 'z' or 'y'")
    centres = default_hole_centres(V) if hole_centres is None else np.asarray(hole_centres, dtype=np.float64)
    near = np.zeros(V.shape[0], dtype=bool)
    for c in centres.reshape(-1, 3):
        near |= np.linalg.norm(V - c, axis=1) < hole_radius
    F = F[~near[F].any(axis=1)]
    used = np.zeros(V.shape[0], dtype=bool)
    used[F.reshape(-1)] = True
    new = np.cumsum(used) - 1
    V, F = V[used], new[F]
    H = float(V[:, 2].max())
    knee = np.array([V[:, 0].max() + 0.3, 0.0, 0.28 * H])
    speck = box(knee - 0.015, knee + 0.015)
    chest = np.array([0.0, 0.0, 0.7 * H])
    inner = box(chest - 0.02, chest + 0.02)
    body_area = float(face_areas(V, F).sum())
    stray_area = float(face_areas(*speck).sum() + face_areas(*inner).sum())
    n_body = V.shape[0]
    V = np.concatenate([V, speck[0], inner[0]])
    F = np.concatenate([F, speck[1] + n_body, inner[1] + n_body + 8])
    if up == "y":
        V = np.stack([V[:, 0], V[:, 2], -V[:, 1]], axis=1)
    V = (V + np.asarray(offset, dtype=np.float64)) * _UNIT_SCALE[units]
    facts = {
        "holes": int(len(centres.reshape(-1, 3))),
        "stray_components": 2,
        "stray_area_share": stray_area / (body_area + stray_area),
        "body_vertices": int(n_body),
    }
    return V, F, facts
