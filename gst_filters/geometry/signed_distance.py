"""Exact signed distance to a closed triangle mesh (open3d ray casting).

The distance is open3d's exact point-triangle distance; its sign comes from
the parity of rays cast from the point, which a ray through an edge or a
vertex of the mesh gets wrong, so the sign is the majority of
:data:`SIGN_RAYS` rays.  Used by the drape's body contact and gates
(:class:`~gst_filters.drape.contact.body.BodySDF`) and by the pattern
placement's checks.
"""

from __future__ import annotations

import numpy as np

__all__ = ["SIGN_RAYS", "scene_signed_distance", "signed_distance"]

#: rays whose majority gives the sign of an exact signed distance: one ray's
#: parity is wrong where it passes through an edge or vertex of the body (on
#: the pear body a skirt hem vertex 109 mm outside reads -109 mm with one
#: ray); 5 rays cost 25 % more than one on 80k points
SIGN_RAYS = 5


def scene_signed_distance(scene, X) -> np.ndarray:
    """Signed distance of points to the closed mesh of an open3d scene.

    Parameters
    ----------
    scene : open3d.t.geometry.RaycastingScene
        holding a closed triangle mesh.
    X : (k, 3) float
        query points (queried in float32).

    Returns
    -------
    d : (k,) float64
        exact distance, positive outside; the sign by the majority of
        :data:`SIGN_RAYS` rays' parity.
    """
    import open3d as o3d

    # open3d's stubs lack Tensor(np_array) without a dtype and device
    q = o3d.core.Tensor(np.ascontiguousarray(np.asarray(X, dtype=np.float32).reshape(-1, 3)))  # type: ignore[call-overload]
    return scene.compute_signed_distance(q, nsamples=SIGN_RAYS).numpy().astype(np.float64)


def signed_distance(V, F, X) -> np.ndarray:
    """(k,) :func:`scene_signed_distance` of points ``X`` to the closed mesh ``(V, F)``."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    verts = np.ascontiguousarray(np.asarray(V, dtype=np.float32))
    tris = np.ascontiguousarray(np.asarray(F, dtype=np.uint32))
    scene.add_triangles(o3d.core.Tensor(verts), o3d.core.Tensor(tris))  # type: ignore[call-overload]
    return scene_signed_distance(scene, X)
