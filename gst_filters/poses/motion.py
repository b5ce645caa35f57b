"""A motion sampled at times: every bone's rotation and the root's
translation between the keyframes.

Between two keyframes each bone's rotation follows a cubic Bezier curve on
the unit quaternions (Shoemake's construction: de Casteljau's algorithm
with slerp), and the translation the cubic Hermite curve of the same
tangents.  A keyframe's tangent is the time-weighted mean of the angular
(or linear) velocities of the segments on either side (a non-uniform
Catmull-Rom spline), so the velocity is continuous through every keyframe;
at a keyframe that stops (the first, the last and those marked ``stop``)
it is zero, and the segments there ease in and out like smoothstep.
Before the first keyframe the body holds the first pose, after the last
the last.
"""

from __future__ import annotations

import numpy as np

from gst_filters.errors import BadParameterError
from gst_filters.poses.kinematics import Rig, bone_rotations, skinning_transforms
from gst_filters.poses.rotations import matrix_quaternion, qconj, qexp, qlog, qmul, quaternion_matrix, slerp
from gst_filters.poses.spec import Motion

__all__ = ["sample_motion", "frame_times", "key_times", "skinning_frames", "MAX_FRAMES"]

#: the most frames one motion is sampled at (10 minutes at 30 fps)
MAX_FRAMES = 18000


def key_times(motion: Motion) -> np.ndarray:
    """(k,) the keyframes' times (s)."""
    return np.array([t for t, _ in motion.keyframes], dtype=np.float64)


def frame_times(motion: Motion, fps: float) -> np.ndarray:
    """Times 0, 1/fps, ... up to the motion's duration (the duration itself
    included where it falls on a frame), at least one frame.

    Raises
    ------
    BadParameterError
        ``fps`` not a positive finite number, or more than :data:`MAX_FRAMES` frames.
    """
    fps = float(fps)
    if not np.isfinite(fps) or fps <= 0:
        raise BadParameterError(f"frames per second must be a positive number, got {fps:g}")
    n = int(np.floor(motion.duration * fps + 1e-9)) + 1
    if n > MAX_FRAMES:
        raise BadParameterError(
            f"motion {motion.name!r}: {motion.duration:g} s at {fps:g} frames a second is {n} frames "
            f"(at most {MAX_FRAMES})"
        )
    return np.arange(n, dtype=np.float64) / fps


def _key_arrays(motion: Motion, rig: Rig):
    """(k, b, 4) every keyframe's bone quaternions (each bone's on one
    hemisphere from key to key) and (k, 3) translations."""
    Q = np.stack([matrix_quaternion(bone_rotations(rig, p.rotations)) for _, p in motion.keyframes])
    for i in range(1, len(Q)):
        flip = np.sum(Q[i] * Q[i - 1], axis=-1) < 0.0
        Q[i, flip] *= -1.0
    P = np.stack([np.asarray(p.translation, dtype=np.float64) for _, p in motion.keyframes])
    return Q, P


def _tangents(slopes: np.ndarray, dt: np.ndarray, stops) -> np.ndarray:
    """(k, ...) velocity at each keyframe from the (k-1, ...) segment slopes:
    the time-weighted mean of the two sides, zero at a stop."""
    k = len(dt) + 1
    v = np.zeros((k,) + slopes.shape[1:])
    for i in range(1, k - 1):
        if not stops[i]:
            v[i] = (dt[i] * slopes[i - 1] + dt[i - 1] * slopes[i]) / (dt[i - 1] + dt[i])
    return v


def _controls(motion: Motion, rig: Rig):
    """Bezier control points of every segment: quaternions (k-1, 4, b, 4)
    and translations (k-1, 4, 3)."""
    Q, P = _key_arrays(motion, rig)
    t = key_times(motion)
    dt = np.diff(t)
    # angular velocity of each segment, in the bone's frame at its start
    w_seg = qlog(qmul(qconj(Q[:-1]), Q[1:])) / dt[:, None, None]
    v_seg = np.diff(P, axis=0) / dt[:, None]
    w = _tangents(w_seg, dt, motion.stops)
    v = _tangents(v_seg, dt, motion.stops)
    h = dt[:, None, None] / 3.0
    cq = np.stack([Q[:-1], qmul(Q[:-1], qexp(w[:-1] * h)), qmul(Q[1:], qexp(-w[1:] * h)), Q[1:]], axis=1)
    hp = dt[:, None] / 3.0
    cp = np.stack([P[:-1], P[:-1] + v[:-1] * hp, P[1:] - v[1:] * hp, P[1:]], axis=1)
    return t, cq, cp


def _bezier_q(c: np.ndarray, u: float) -> np.ndarray:
    """(b, 4) de Casteljau's algorithm with slerp on (4, b, 4) controls."""
    a = [slerp(c[i], c[i + 1], u) for i in range(3)]
    b = [slerp(a[i], a[i + 1], u) for i in range(2)]
    return slerp(b[0], b[1], u)


def _bezier_p(c: np.ndarray, u: float) -> np.ndarray:
    s = 1.0 - u
    return s**3 * c[0] + 3 * s * s * u * c[1] + 3 * s * u * u * c[2] + u**3 * c[3]


def sample_motion(motion: Motion, rig: Rig, times) -> list:
    """The motion at ``times`` (s): a list of ``(rotations (b, 3, 3),
    translation (3,))``, one a time, for :func:`~.kinematics.skinning_transforms`.

    Raises
    ------
    BadParameterError
        a keyframe rotates a bone the rig does not have, or a time is not finite.
    """
    times = np.atleast_1d(np.asarray(times, dtype=np.float64))
    if not np.isfinite(times).all():
        raise BadParameterError(f"motion {motion.name!r}: the times must be finite")
    for i, (_, p) in enumerate(motion.keyframes):
        unknown = sorted(set(p.rotations) - set(rig.index))
        if unknown:
            raise BadParameterError(
                f"motion {motion.name!r}: keyframe {i}: unknown bone {unknown[0]!r} (the rig has {rig.n_bones} bones)"
            )
    if len(motion.keyframes) == 1:
        R = bone_rotations(rig, motion.keyframes[0][1].rotations)
        P0 = np.asarray(motion.keyframes[0][1].translation, dtype=np.float64)
        return [(R.copy(), P0.copy()) for _ in times]
    t, cq, cp = _controls(motion, rig)
    out = []
    for x in times:
        i = int(np.clip(np.searchsorted(t, x, side="right") - 1, 0, len(t) - 2))
        u = float(np.clip((x - t[i]) / (t[i + 1] - t[i]), 0.0, 1.0))
        out.append((quaternion_matrix(_bezier_q(cq[i], u)), _bezier_p(cp[i], u)))
    return out


def skinning_frames(motion: Motion, rig: Rig, times) -> np.ndarray:
    """(T, b, 4, 4) every bone's A-pose-to-pose transform at each time."""
    return np.stack([skinning_transforms(rig, R, p) for R, p in sample_motion(motion, rig, times)])
