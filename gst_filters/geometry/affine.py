"""Per-triangle affine transforms between two same-topology meshes,
Eqs. (1)-(4) of the seed paper (after Sumner & Popovic 2004).

For a triangle ``(x1, x2, x3)`` and its twin ``(y1, y2, y3)`` a fourth
vertex is added off the plane,

    x4 = x1 + (x2 - x1) x (x3 - x1) / sqrt(|(x2 - x1) x (x3 - x1)|)     (2)

and likewise ``y4``.  With ``X = [x2 - x1, x3 - x1, x4 - x1]`` (columns) and
``Y`` the same for y, the linear part of the affine map is

    Q = Y X^-1                                                          (4)

(the translation drops out).  The square root is Sumner & Popovic's; the
extracted text of the seed paper lacks it.  With it, the fourth edge has the
length of a typical in-plane edge, so Q equals the map itself for every
similarity (rotation, uniform scale); for a general affine map Q still maps
the two in-plane edges exactly, not the normal direction.

Degenerate triangles
--------------------
A triangle is degenerate when twice its area is at most ``rel_area`` times
the square of its longest edge (a needle or a collapsed triangle) or when
its longest edge is below ``1e-12`` times the mesh scale.  Such a triangle
has no usable ``X^-1`` (or no ``y4``); it is reported, excluded
(``valid = False``) and given the identity, never NaN or inf.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gst_filters.errors import BadMeshError
from gst_filters.geometry.mesh import validate_mesh

__all__ = [
    "AffineTransforms",
    "degenerate_faces",
    "triangle_frames",
    "affine_transforms",
    "body_transforms",
    "FrameInverse",
]

#: default relative area threshold of :func:`degenerate_faces`
REL_AREA = 1e-8


@dataclass
class AffineTransforms:
    """Per-triangle linear maps of a mesh pair.

    Attributes
    ----------
    Q : (m, 3, 3) float64
        ``Q[t] = Y_t X_t^-1`` (Eq. 4); the identity where ``valid`` is False.
    valid : (m,) bool
        False for triangles degenerate in either mesh.
    degenerate : (d,) int64
        ids of the excluded triangles (``flatnonzero(~valid)``).
    """

    Q: np.ndarray
    valid: np.ndarray
    degenerate: np.ndarray

    @property
    def degenerate_count(self) -> int:
        return int(self.degenerate.shape[0])


def _frames(V, F, rel_area: float):
    """Frames X (Eq. 2, columns) and the degenerate mask, from one pass over
    the edges."""
    e1 = V[F[:, 1]] - V[F[:, 0]]
    e2 = V[F[:, 2]] - V[F[:, 0]]
    e3 = e2 - e1
    n = np.cross(e1, e2)
    nn = np.sqrt(np.einsum("ij,ij->i", n, n))
    lmax2 = np.maximum(
        np.maximum(np.einsum("ij,ij->i", e1, e1), np.einsum("ij,ij->i", e2, e2)), np.einsum("ij,ij->i", e3, e3)
    )
    scale = max(float(np.abs(V).max()), 1e-300)
    degenerate = (nn <= rel_area * lmax2) | (lmax2 <= (1e-12 * scale) ** 2)
    s = np.zeros_like(nn)
    ok = nn > 0
    s[ok] = 1.0 / np.sqrt(nn[ok])
    return np.stack([e1, e2, n * s[:, None]], axis=2), degenerate


def _inv3(X):
    """Inverse of a stack of 3x3 matrices by the adjugate (rows of X^-1 are
    the cross products of X's columns over det X)."""
    a, b, c = X[:, :, 0], X[:, :, 1], X[:, :, 2]
    r0, r1, r2 = np.cross(b, c), np.cross(c, a), np.cross(a, b)
    det = np.einsum("ij,ij->i", a, r0)
    return np.stack([r0, r1, r2], axis=1) / det[:, None, None]


def degenerate_faces(V, F, rel_area: float = REL_AREA) -> np.ndarray:
    """Boolean mask of degenerate triangles (see the module notes).

    Parameters
    ----------
    V : (n, 3) float64
    F : (m, 3) int64
    rel_area : float
        threshold on ``2 * area / longest_edge**2`` (no triangle is above
        ~0.87, the equilateral value).

    Returns
    -------
    (m,) bool
    """
    return _frames(V, F, rel_area)[1]


def triangle_frames(V, F):
    """The frame ``X = [x2 - x1, x3 - x1, x4 - x1]`` of every triangle, Eq. (2).

    Parameters
    ----------
    V : (n, 3) float64
    F : (m, 3) int64

    Returns
    -------
    X : (m, 3, 3) float64
        edge vectors as columns; the third column is the scaled normal
        ``n / sqrt(|n|)`` with ``n = (x2 - x1) x (x3 - x1)`` (zero where
        ``|n| = 0``).
    """
    return _frames(V, F, REL_AREA)[0]


def _pair_transforms(VA, VB, F, rel_area: float, what: str) -> AffineTransforms:
    XA, dA = _frames(VA, F, rel_area)
    XB, dB = _frames(VB, F, rel_area)
    valid = ~(dA | dB)
    m = F.shape[0]
    if not valid.any():
        raise BadMeshError(
            f"{what}: all {m} triangles are degenerate (zero area or needle-shaped); "
            "no affine transform can be computed"
        )
    Q = np.broadcast_to(np.eye(3), (m, 3, 3)).copy()
    Q[valid] = XB[valid] @ _inv3(XA[valid])
    # a finite input with a non-degenerate frame cannot give NaN; keep the
    # promise even under overflow
    bad = ~np.isfinite(Q).all(axis=(1, 2))
    if bad.any():
        valid &= ~bad
        Q[bad] = np.eye(3)
    return AffineTransforms(Q=Q, valid=valid, degenerate=np.flatnonzero(~valid))


def affine_transforms(
    VA, FA, VB, FB=None, *, rel_area: float = REL_AREA, what: str = "affine transforms"
) -> AffineTransforms:
    """Per-triangle affine maps from mesh A onto mesh B, Eqs. (1)-(4).

    Parameters
    ----------
    VA, VB : (n, 3) float
        the two versions of one mesh (same vertex order), e.g. a garment
        draped on the standard body (A_i) and on a target body (B_i).
    FA, FB : (m, 3) int
        their faces, which must be identical (``FB`` may be omitted).
    rel_area : float
        degeneracy threshold, see :func:`degenerate_faces`.
    what : str
        name used in error messages.

    Returns
    -------
    AffineTransforms

    Raises
    ------
    BadMeshError
        invalid meshes, topology mismatch, or every triangle degenerate.
    """
    VA, FA = validate_mesh(VA, FA, f"{what}, mesh A")
    if FB is None:
        FB = FA
    VB, FB = validate_mesh(VB, FB, f"{what}, mesh B")
    if VA.shape != VB.shape or FA.shape != FB.shape or not np.array_equal(FA, FB):
        raise BadMeshError(
            f"{what}: the pair differs in topology: A has {VA.shape[0]} vertices and "
            f"{FA.shape[0]} faces, B has {VB.shape[0]} vertices and {FB.shape[0]} faces"
            + (" (face lists differ)" if FA.shape == FB.shape and VA.shape == VB.shape else "")
        )
    return _pair_transforms(VA, VB, FA, rel_area, what)


def body_transforms(V_standard, V_target, F, *, rel_area: float = REL_AREA) -> AffineTransforms:
    """The body's own per-triangle transform, standard -> target body (Eq. 4
    on the body pair).  Used where no garment style covers a body triangle,
    as the "body" transfer mode, and to anchor translation in a transfer.

    Parameters
    ----------
    V_standard, V_target : (n, 3) float
    F : (m, 3) int
        the bodies' shared faces.
    """
    return affine_transforms(
        V_standard, F, V_target, F, rel_area=rel_area, what="body transforms (standard -> target body)"
    )


class FrameInverse:
    """``X^-1`` of every triangle of one (standard) mesh, kept to map it onto
    many targets: :meth:`transforms` costs one frame and one 3x3 product per
    triangle (what a size run needs: one standard body, many target bodies).

    Parameters
    ----------
    V : (n, 3) float, F : (m, 3) int
    rel_area : float
    """

    def __init__(self, V, F, *, rel_area: float = REL_AREA, what: str = "standard body"):
        self.V, self.F = validate_mesh(V, F, what)
        self.rel_area = rel_area
        self.what = what
        X, deg = _frames(self.V, self.F, rel_area)
        self.valid = ~deg
        if not self.valid.any():
            raise BadMeshError(f"{what}: all {self.F.shape[0]} triangles are degenerate")
        self.Xinv = _inv3(X[self.valid])

    def transforms(self, V_target) -> AffineTransforms:
        """Eq. (4) from this mesh onto ``V_target`` (same topology)."""
        Vt = np.asarray(V_target, dtype=np.float64)
        if Vt.shape != self.V.shape:
            raise BadMeshError(f"{self.what}: target has {Vt.shape[0]} vertices, expected {self.V.shape[0]}")
        if not np.isfinite(Vt).all():
            raise BadMeshError(f"{self.what}: target has NaN or inf vertices")
        m = self.F.shape[0]
        Y, deg = _frames(Vt, self.F, self.rel_area)
        valid = self.valid & ~deg
        Q = np.broadcast_to(np.eye(3), (m, 3, 3)).copy()
        Qv = Y[self.valid] @ self.Xinv
        keep = valid[self.valid]
        Q[np.flatnonzero(self.valid)[keep]] = Qv[keep]
        bad = ~np.isfinite(Q).all(axis=(1, 2))
        if bad.any():
            valid &= ~bad
            Q[bad] = np.eye(3)
        return AffineTransforms(Q=Q, valid=valid, degenerate=np.flatnonzero(~valid))
