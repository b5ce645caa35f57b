"""The pose and motion specs (docs/poses.md, "Pose and motion files").

A pose is a plain JSON-like object::

    {"rotations": {"spine03": {"axis": [1, 0, 0], "degrees": 20},
                   "root": {"quaternion": [0.924, 0, 0, 0.383]}},
     "translation": [0, -0.3, 0]}

``rotations`` maps a rig bone's name to its rotation about the bone's joint
in the body's A-pose axes (x to the body's left, y to its back, z up),
carried by the bone's posed parent (:mod:`.kinematics`); ``root`` turns the
whole body (its heading about z), ``translation`` (metres) moves it.  A
rotation is written as ``{"axis": [x, y, z], "degrees": a}``,
``{"quaternion": [w, x, y, z]}`` (unit within 1e-3) or ``{"matrix": 3x3}``
(orthonormal within 1e-3, determinant +1), or as a list of these applied
in order (the first first).

A motion is timed keyframes of poses::

    {"name": "lean", "description": "...", "duration": 3.0,
     "poses": {"bent": POSE},
     "keyframes": [{"time": 0, "name": "a_pose", "pose": {}},
                   {"time": 2, "name": "bent", "pose": "bent", "stop": true}]}

A keyframe's ``pose`` is a pose or the name of one of the motion's
``poses``; ``translation`` on a keyframe replaces its pose's; ``name``
makes it a key pose (unique in the motion); ``stop`` (default false) asks
for zero velocity there.  The body is at rest at the first and the last
keyframe; after the last it holds that pose until ``duration`` (default:
the last keyframe's time), before the first it holds the first.
"""

from __future__ import annotations

import math
import numbers
import re
from dataclasses import dataclass, field

import numpy as np

from gst_filters.errors import BadParameterError
from gst_filters.poses.rotations import axis_angle_matrix, quaternion_matrix

__all__ = ["Pose", "Motion", "parse_pose", "parse_motion", "parse_rotation", "ROTATION_TOLERANCE"]

#: how far a quaternion's norm from 1, or a matrix from orthonormal (largest
#: entry of R^T R - I, and of det R - 1), may be and still be a rotation
ROTATION_TOLERANCE = 1e-3

#: a key pose's name (it names a file, ``keypose_NAME.ply``, and a layer)
_KEY_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}\Z")

_POSE_KEYS = {"rotations", "translation", "description"}
_KEYFRAME_KEYS = {"time", "name", "pose", "translation", "stop"}
_MOTION_KEYS = {"name", "description", "duration", "poses", "keyframes"}


@dataclass(frozen=True)
class Pose:
    """Bone rotations (label -> (3, 3), the root's included) and the
    root's translation (3,), metres."""

    rotations: dict = field(default_factory=dict)
    translation: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass(frozen=True)
class Motion:
    """Timed keyframes of poses.

    ``keyframes``: ``(time_s, Pose)`` in increasing time; ``key_names``: each
    keyframe's name or None (the named ones are the key poses);
    ``stops``: whether the body is at rest at each keyframe (the first and
    the last always are); ``duration``: the motion's length in seconds
    (at least the last keyframe's time)."""

    name: str
    description: str
    keyframes: list
    key_names: list
    stops: list
    duration: float

    def key_poses(self) -> list:
        """``(name, time_s, Pose)`` of the named keyframes, in time order."""
        return [(n, t, p) for n, (t, p) in zip(self.key_names, self.keyframes) if n is not None]

    def bones(self) -> list:
        """The bone names any keyframe rotates, sorted."""
        return sorted({b for _, p in self.keyframes for b in p.rotations})


def _number(x, where: str) -> float:
    if isinstance(x, bool) or not isinstance(x, numbers.Real) or not math.isfinite(float(x)):
        raise BadParameterError(f"{where}: expects a finite number, got {x!r}")
    return float(x)


def _vector(x, n: int, where: str) -> np.ndarray:
    if not isinstance(x, (list, tuple)) or len(x) != n:
        raise BadParameterError(f"{where}: expects a list of {n} numbers, got {x!r}")
    return np.array([_number(v, where) for v in x], dtype=np.float64)


def _not_a_rotation(where: str, why: str) -> BadParameterError:
    return BadParameterError(f"{where}: not a rotation ({why})")


def parse_rotation(obj, where: str = "rotation") -> np.ndarray:
    """(3, 3) rotation of one rotation object (or a list of them, applied
    in order); anything else raises BadParameterError "not a rotation"."""
    if isinstance(obj, list) and obj and all(isinstance(o, dict) for o in obj):
        R = np.eye(3)
        for i, o in enumerate(obj):
            R = parse_rotation(o, f"{where} [{i}]") @ R
        return R
    if not isinstance(obj, dict):
        raise _not_a_rotation(where, f"expects axis and degrees, a quaternion or a matrix, got {obj!r}")
    keys = set(obj)
    try:
        if keys == {"axis", "degrees"}:
            axis = _vector(obj["axis"], 3, where)
            if not np.linalg.norm(axis) > 1e-9:
                raise _not_a_rotation(where, "the axis has length 0")
            return axis_angle_matrix(axis, _number(obj["degrees"], where))
        if keys == {"quaternion"}:
            q = _vector(obj["quaternion"], 4, where)
            norm = float(np.linalg.norm(q))
            if abs(norm - 1.0) > ROTATION_TOLERANCE:
                raise _not_a_rotation(where, f"the quaternion's norm is {norm:.6g}, not 1")
            return quaternion_matrix(q / norm)
        if keys == {"matrix"}:
            return _matrix(obj["matrix"], where)
    except BadParameterError as exc:
        if "not a rotation" in str(exc):
            raise
        raise _not_a_rotation(where, str(exc).removeprefix(f"{where}: ")) from None
    raise _not_a_rotation(
        where, f"expects keys axis and degrees, quaternion or matrix, got {', '.join(sorted(keys)) or 'none'}"
    )


def _matrix(m, where: str) -> np.ndarray:
    if not isinstance(m, (list, tuple)) or len(m) != 3:
        raise _not_a_rotation(where, "the matrix must be 3 rows of 3 numbers")
    M = np.stack([_vector(row, 3, where) for row in m])
    err = float(np.abs(M.T @ M - np.eye(3)).max())
    if err > ROTATION_TOLERANCE:
        raise _not_a_rotation(where, f"the matrix is not orthonormal (R^T R - I up to {err:.3g})")
    det = float(np.linalg.det(M))
    if abs(det - 1.0) > ROTATION_TOLERANCE:
        raise _not_a_rotation(where, f"the matrix's determinant is {det:.6g}, not +1")
    U, _, Vt = np.linalg.svd(M)
    return U @ Vt  # the nearest rotation


def parse_pose(obj, rig_labels=None, source: str = "pose") -> Pose:
    """A :class:`Pose` from a plain object (docs/poses.md).

    Parameters
    ----------
    obj : dict
        ``rotations`` (bone name -> rotation), ``translation`` (3 numbers,
        metres), ``description`` (text, not used); each optional.
    rig_labels : sequence of str, optional
        the rig's bone names: a bone not among them is refused.
    source : str
        what the object came from, the start of every error.

    Raises
    ------
    BadParameterError
        not an object, an unknown key, a bone the rig does not have, a
        rotation that is not one, a translation that is not 3 numbers.
    """
    if not isinstance(obj, dict):
        raise BadParameterError(f"{source}: a pose must be an object, got {type(obj).__name__}")
    extra = sorted(set(obj) - _POSE_KEYS)
    if extra:
        raise BadParameterError(f"{source}: unknown key {extra[0]!r} (a pose has {', '.join(sorted(_POSE_KEYS))})")
    rots = obj.get("rotations", {})
    if not isinstance(rots, dict):
        raise BadParameterError(f"{source}: rotations must be an object of bone name -> rotation")
    known = None if rig_labels is None else set(rig_labels)
    out = {}
    for name in sorted(rots):
        if not isinstance(name, str) or not name:
            raise BadParameterError(f"{source}: a bone name must be a non-empty string, got {name!r}")
        if known is not None and name not in known:
            raise BadParameterError(f"{source}: unknown bone {name!r} (the rig has {len(known)} bones)")
        out[name] = parse_rotation(rots[name], f"{source}: bone {name!r}")
    t = _vector(obj["translation"], 3, f"{source}: translation") if "translation" in obj else np.zeros(3)
    return Pose(out, t)


def _keyframe(obj, i: int, poses: dict, rig_labels, source: str):
    where = f"{source}: keyframe {i}"
    if not isinstance(obj, dict):
        raise BadParameterError(f"{where}: must be an object, got {type(obj).__name__}")
    extra = sorted(set(obj) - _KEYFRAME_KEYS)
    if extra:
        raise BadParameterError(
            f"{where}: unknown key {extra[0]!r} (a keyframe has {', '.join(sorted(_KEYFRAME_KEYS))})"
        )
    if "time" not in obj:
        raise BadParameterError(f"{where}: has no time")
    t = _number(obj["time"], f"{where}: time")
    if t < 0:
        raise BadParameterError(f"{where}: time must be >= 0 s, got {t:g}")
    name = obj.get("name")
    if name is not None and (not isinstance(name, str) or not _KEY_NAME.match(name)):
        raise BadParameterError(f"{where}: name must be letters, digits, '_', '-' or '.', got {name!r}")
    p = obj.get("pose", {})
    if isinstance(p, str):
        if p not in poses:
            valid = ", ".join(sorted(poses)) or "none"
            raise BadParameterError(f"{where}: unknown pose {p!r} (the motion's poses: {valid})")
        pose = poses[p]
    else:
        pose = parse_pose(p, rig_labels, f"{where} (t={t:g} s)")
    if "translation" in obj:
        pose = Pose(pose.rotations, _vector(obj["translation"], 3, f"{where}: translation"))
    stop = obj.get("stop", False)
    if not isinstance(stop, bool):
        raise BadParameterError(f"{where}: stop must be true or false, got {stop!r}")
    return t, pose, name, stop


def parse_motion(obj, rig_labels=None, source: str = "motion") -> Motion:
    """A :class:`Motion` from a plain object (docs/poses.md).

    Raises
    ------
    BadParameterError
        not an object, an unknown key, no keyframes ("a motion with no
        frames"), times not increasing or negative, a key name given twice,
        a duration shorter than the keyframes, or a bad pose.
    """
    if not isinstance(obj, dict):
        raise BadParameterError(f"{source}: a motion must be an object, got {type(obj).__name__}")
    extra = sorted(set(obj) - _MOTION_KEYS)
    if extra:
        raise BadParameterError(f"{source}: unknown key {extra[0]!r} (a motion has {', '.join(sorted(_MOTION_KEYS))})")
    name = obj.get("name", "")
    description = obj.get("description", "")
    if not isinstance(name, str) or not isinstance(description, str):
        raise BadParameterError(f"{source}: name and description must be text")
    src = f"{source}: motion {name!r}" if name else source
    raw_poses = obj.get("poses", {})
    if not isinstance(raw_poses, dict):
        raise BadParameterError(f"{src}: poses must be an object of pose name -> pose")
    poses = {k: parse_pose(v, rig_labels, f"{src}: pose {k!r}") for k, v in raw_poses.items()}
    frames = obj.get("keyframes")
    if not isinstance(frames, list) or not frames:
        raise BadParameterError(f"{src}: has no keyframes (a motion needs at least one frame)")
    keys = [_keyframe(f, i, poses, rig_labels, src) for i, f in enumerate(frames)]
    times = [k[0] for k in keys]
    for i in range(1, len(times)):
        if not times[i] > times[i - 1]:
            raise BadParameterError(
                f"{src}: keyframe {i}: time {times[i]:g} s is not after the previous keyframe's {times[i - 1]:g} s"
            )
    names = [k[2] for k in keys]
    seen: set = set()
    for n in names:
        if n is not None and n in seen:
            raise BadParameterError(f"{src}: key pose name {n!r} is given twice")
        seen.add(n)
    duration = _number(obj["duration"], f"{src}: duration") if "duration" in obj else times[-1]
    if duration < times[-1]:
        raise BadParameterError(f"{src}: duration {duration:g} s is shorter than the last keyframe's {times[-1]:g} s")
    stops = [k[3] for k in keys]
    stops[0] = stops[-1] = True
    return Motion(name, description, [(k[0], k[1]) for k in keys], names, stops, duration)
