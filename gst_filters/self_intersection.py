"""Independent checks of a drape that need pymeshlab (the filter room).

The drape kernel takes the self-intersection test as a callback so that it
stays free of pymeshlab; :func:`self_intersecting_faces` is that callback:
MeshLab's own "Select Self Intersecting Faces"
(``compute_selection_by_self_intersections_per_face``), not our collision
code.  The drape uses the faces it selects both for the gate and to untangle
a settled drape (``DrapeParams.untangle``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["count_self_intersecting_faces", "self_intersecting_faces"]


def self_intersecting_faces(V, F) -> np.ndarray:
    """Per-face boolean mask of the faces of ``(V, F)`` that intersect
    another face (pymeshlab)."""
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(
        pymeshlab.Mesh(
            vertex_matrix=np.ascontiguousarray(V, dtype=np.float64),
            face_matrix=np.ascontiguousarray(F, dtype=np.int32),
        ),
        "garment",
    )
    ms.compute_selection_by_self_intersections_per_face()
    return np.asarray(ms.current_mesh().face_selection_array(), dtype=bool)


def count_self_intersecting_faces(V, F) -> int:
    """Number of faces of ``(V, F)`` that intersect another face (pymeshlab)."""
    return int(np.count_nonzero(self_intersecting_faces(V, F)))
