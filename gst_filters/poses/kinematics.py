"""Forward kinematics of a body's rig: a pose's bone rotations to each
bone's skinning transform.

A rig (``io.bodies.load_rig``) holds every bone's world transform in the
body's A-pose (``rest``, (b, 4, 4), rigid).  A pose gives some bones a
rotation about the bone's joint (its rest origin), written in the body's
A-pose axes (x to the body's left, y to its back, z up) and carried by the
bone's posed parent; bones it does not name keep their rest orientation
relative to their parent.  The root may also be translated and rotated
(the body's place and heading in the world).

:func:`skinning_transforms` returns, for every bone, the rigid transform
that takes a point of the A-pose body to the posed body (posed world times
rest world inverse), which :mod:`.skinning` blends per vertex.
"""

from __future__ import annotations

import numpy as np

from gst_filters.errors import BadParameterError

__all__ = ["Rig", "bone_rotations", "posed_bones", "skinning_transforms"]


class Rig:
    """A skeleton with its A-pose transforms and the body's skinning weights.

    Parameters
    ----------
    labels : (b,) str
    parents : (b,) int
        parent of each bone (-1 for the root); every parent precedes its child.
    rest : (b, 4, 4) float
        world transform of each bone in the A-pose (rigid).
    vertex_bones : (n, k) int, vertex_weights : (n, k) float
        each body vertex's bones and weights (rows summing to 1).
    """

    def __init__(self, labels, parents, rest, vertex_bones, vertex_weights):
        self.labels = [str(s) for s in np.asarray(labels).tolist()]
        self.parents = np.asarray(parents, dtype=np.int64)
        self.rest = np.asarray(rest, dtype=np.float64)
        self.vertex_bones = np.asarray(vertex_bones, dtype=np.int64)
        self.vertex_weights = np.asarray(vertex_weights, dtype=np.float64)
        b = len(self.labels)
        if self.parents.shape != (b,) or self.rest.shape != (b, 4, 4):
            raise BadParameterError(
                f"rig: {b} bone labels, but parents {self.parents.shape} and rest transforms {self.rest.shape}"
            )
        if np.any(self.parents >= np.arange(b)):
            raise BadParameterError("rig: every bone's parent must come before it")
        if self.vertex_bones.shape != self.vertex_weights.shape or self.vertex_bones.ndim != 2:
            raise BadParameterError(
                f"rig: vertex bones {self.vertex_bones.shape} and weights {self.vertex_weights.shape} differ"
            )
        if len(self.vertex_bones) and (self.vertex_bones.min() < 0 or self.vertex_bones.max() >= b):
            raise BadParameterError(f"rig: a vertex names a bone outside 0..{b - 1}")
        R = self.rest[:, :3, :3]
        if not np.allclose(np.einsum("bji,bjk->bik", R, R), np.eye(3), atol=1e-6):
            raise BadParameterError("rig: the rest transforms are not rigid")
        self.index = {name: i for i, name in enumerate(self.labels)}

    @classmethod
    def from_arrays(cls, arrays: dict) -> Rig:
        """From ``load_rig``'s dict."""
        return cls(
            arrays["bone_labels"],
            arrays["bone_parents"],
            arrays["bone_poses"],
            arrays["vertex_bone_indices"],
            arrays["vertex_bone_weights"],
        )

    @property
    def n_bones(self) -> int:
        return len(self.labels)

    @property
    def n_vertices(self) -> int:
        return len(self.vertex_bones)

    def joints(self) -> np.ndarray:
        """(b, 3) each bone's joint (rest origin)."""
        return self.rest[:, :3, 3].copy()


def bone_rotations(rig: Rig, rotations: dict) -> np.ndarray:
    """(b, 3, 3) rotation of every bone from ``{label: (3, 3)}`` (identity
    for the bones not named); an unknown label raises BadParameterError."""
    out = np.tile(np.eye(3), (rig.n_bones, 1, 1))
    for name, R in rotations.items():
        if name not in rig.index:
            raise BadParameterError(f"pose: unknown bone {name!r} (the rig has {rig.n_bones} bones)")
        out[rig.index[name]] = np.asarray(R, dtype=np.float64)
    return out


def posed_bones(rig: Rig, rotations, translation=None) -> np.ndarray:
    """(b, 4, 4) world transform of every bone in the pose.

    Parameters
    ----------
    rig : Rig
    rotations : (b, 3, 3) float
        each bone's rotation in the A-pose axes (:func:`bone_rotations`).
    translation : (3,) float, optional
        the root's move from its rest place (metres).
    """
    rest = rig.rest
    Rr = rest[:, :3, :3]
    # the rotation in each bone's own rest axes: Rr^T R Rr
    local_rot = np.einsum("bji,bjk,bkl->bil", Rr, np.asarray(rotations, dtype=np.float64), Rr)
    out = np.empty_like(rest)
    for b in range(rig.n_bones):
        Q = np.eye(4)
        Q[:3, :3] = local_rot[b]
        p = rig.parents[b]
        if p < 0:
            W = rest[b] @ Q
            if translation is not None:
                W = W.copy()
                W[:3, 3] += np.asarray(translation, dtype=np.float64)
        else:
            # the rest transform relative to the parent, then the bone's own rotation
            W = out[p] @ (_rigid_inverse(rest[p]) @ rest[b]) @ Q
        out[b] = W
    return out


def skinning_transforms(rig: Rig, rotations, translation=None) -> np.ndarray:
    """(b, 4, 4) rigid transform of every bone from the A-pose to the pose
    (posed world times rest world inverse)."""
    posed = posed_bones(rig, rotations, translation)
    inv = np.stack([_rigid_inverse(T) for T in rig.rest])
    return np.einsum("bij,bjk->bik", posed, inv)


def _rigid_inverse(T):
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out
