"""Independent checks of a drape that need pymeshlab (the filter room).

The drape kernel takes the self-intersection count as a callback so that it
stays free of pymeshlab; :func:`count_self_intersecting_faces` is that
callback: MeshLab's own "Select Self Intersecting Faces"
(``compute_selection_by_self_intersections_per_face``), not our collision code.
"""

from __future__ import annotations

import numpy as np

__all__ = ["count_self_intersecting_faces"]


def count_self_intersecting_faces(V, F) -> int:
    """Number of faces of ``(V, F)`` that intersect another face (pymeshlab)."""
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
    return int(ms.current_mesh().selected_face_number())
