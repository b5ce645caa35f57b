"""BVH motion capture onto the rig, and a motion written as BVH (docs/poses.md,
"Motion capture (BVH)").

:func:`parse_bvh` reads a BVH file (Biovision's hierarchy and motion
sections: joints, offsets, channels, frames).  :func:`bvh_motion_object`
retargets its frames onto a body's rig as a plain motion object of the
motion spec (:mod:`.spec`), which :func:`~.spec.parse_motion` checks and
``gst pose convert`` writes as a motion file.  :func:`bvh_text` writes a
motion on a rig as a BVH file (``gst pose export``), which reads back to
the same motion.

Retargeting, in the rig's A-pose axes (x to the body's left, y to its
back, z up):

1. **Joints by name** (:func:`humanoid_joints`) in the usual conventions
   (CMU's and Mixamo's ``LeftUpLeg`` / ``LeftArm``, Poser's ``lThigh`` /
   ``lShldr``, ``thigh_l``, ``Bip01 L Thigh``, ``LeftHip`` / ``LeftKnee``,
   the rig's own; any namespace such as ``mixamorig:`` dropped): the hips
   (the last joint the legs and the head share), head, both legs (thigh, shin, foot) and arms (upper
   arm, forearm) are required, the collars, hands, neck and spine joints
   used where present.  The spine and neck joints between the hips and
   the head are spread over the rig's five spine and three neck bones.
2. **Axes**: the body's in the file's zero pose (every channel 0; up the
   coordinate axis nearest its hips-to-head direction, left from its right
   thigh to its left), and the world's at the first frame taken (up the
   coordinate axis nearest the hips' up there, left the hips' left made
   level), which faces the first frame to the rig's front.
3. **Rotations**: each mapped joint's world turn from the zero pose is
   given to its rig bone, after the turn of the rig's A-pose onto the
   file's zero pose (the body axes for the hips, spine, neck and head; for
   a limb bone, then the smallest turn laying it along the file's bone),
   so that a T-pose file's arms are not added to the A-pose's.  Bones
   without a joint in the file keep their A-pose place on their parent.
4. **The root's path**: the hips' move from the first frame, scaled by the
   rig's leg length over the file's (the file's units do not matter), the
   body raised or lowered so its lowest foot joint is where the A-pose has
   it at the first frame.
5. **Arms off the body** (with the body's mesh, :func:`arm_clearance`):
   a hanging upper arm turned out to at least :data:`ARM_SPREAD` degrees,
   and further out of the body's hips.

The motion starts in the A-pose (``lead_in`` seconds before the file's
first frame, as every motion of the library does, so a garment fitted in
the A-pose starts where it is), plays the file's first and last ``ease``
seconds from and to rest (:func:`eased_times`), takes its frames at up to
``fps`` keyframes a second and names a key pose every ``key_every``
seconds of the capture and at its last frame.
"""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import maximum_filter
from scipy.spatial.transform import Rotation

from gst_filters.errors import BadFileError, BadParameterError
from gst_filters.poses.body import body_parts
from gst_filters.poses.kinematics import Rig, posed_bones
from gst_filters.poses.rotations import axis_angle_matrix, matrix_quaternion

__all__ = [
    "Bvh",
    "parse_bvh",
    "humanoid_joints",
    "bvh_motion_object",
    "eased_times",
    "bvh_text",
    "arm_clearance",
    "zero_pose",
    "MAX_BVH_JOINTS",
    "MAX_BVH_FRAMES",
]

#: the most joints and frames a BVH file may have
MAX_BVH_JOINTS = 1000
MAX_BVH_FRAMES = 200_000

#: the gap (m) kept between a hanging arm's skin and the body below it, and
#: the softness of that bound
ARM_GAP = 0.01
ARM_SOFTNESS = 0.01
#: where along the forearm (0: the elbow, 1: the wrist, beyond: the hand) the arm is kept clear
ARM_POINTS = (0.0, 0.5, 1.0, 1.3)
#: the least spread (degrees from straight down, outwards, in the chest's
#: axes) of a hanging upper arm, and the softness of that bound: the A-pose's
#: 43 lowered by the 14 that the library's motions lower it at most (more,
#: and the upper arm sinks into the side of a fuller body's chest, where
#: cloth is caught: docs/poses.md, "The motion library")
ARM_SPREAD = 29.0
ARM_SPREAD_SOFTNESS = 3.0
#: the cells (m) of :func:`arm_clearance`'s table of the body's width, and
#: how many cells either side a point is compared with
ARM_CELL = 0.02
ARM_REACH = 2


_CHANNELS = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
_AXES = {"X": 0, "Y": 1, "Z": 2}


@dataclass(frozen=True)
class Bvh:
    """A BVH file's skeleton and frames.

    ``names``, ``parents`` (-1 for the root; parents precede children),
    ``offsets`` (j, 3) in the file's units, ``channels`` (per joint, the
    channel names in the file's order), ``ends`` (j, 3) the mean offset of
    a joint's end sites (NaN where it has none), ``frames`` (n, c) the
    channel values, ``frame_time`` (s)."""

    names: list
    parents: np.ndarray
    offsets: np.ndarray
    channels: list
    ends: np.ndarray
    frames: np.ndarray
    frame_time: float

    def channel_start(self) -> np.ndarray:
        """(j,) each joint's first column in ``frames``."""
        return np.cumsum([0] + [len(c) for c in self.channels])[:-1]


class _Tokens:
    """The hierarchy's words, each with its line (a joint's name is the
    rest of its line: names may hold spaces, "Bip01 L Thigh")."""

    def __init__(self, lines, source: str):
        self.t = []
        for k, line in enumerate(lines):
            self.t += [(w, k) for w in line.replace("{", " { ").replace("}", " } ").split()]
        self.i = 0
        self.source = source

    def error(self, why: str) -> BadFileError:
        return BadFileError(f"{self.source}: not a BVH file ({why})")

    def next(self, what: str) -> str:
        if self.i >= len(self.t):
            raise self.error(f"ends where {what} was expected")
        self.i += 1
        return self.t[self.i - 1][0]

    def name(self) -> str:
        """The rest of the line of the word before."""
        if self.i >= len(self.t) or self.t[self.i][1] != self.t[self.i - 1][1]:
            raise self.error("a joint without a name")
        line = self.t[self.i][1]
        words = []
        while self.i < len(self.t) and self.t[self.i][1] == line and self.t[self.i][0] not in "{}":
            words.append(self.t[self.i][0])
            self.i += 1
        return " ".join(words)

    def expect(self, word: str) -> None:
        got = self.next(repr(word))
        if got != word:
            raise self.error(f"expected {word!r}, got {got[:40]!r}")

    def number(self, what: str) -> float:
        s = self.next(what)
        try:
            x = float(s)
        except ValueError:
            raise self.error(f"{what}: expected a number, got {s[:40]!r}") from None
        if not math.isfinite(x):
            raise self.error(f"{what}: {s[:40]!r} is not a finite number")
        return x


def _joint(tok: _Tokens, name: str, parent: int, out: dict) -> None:
    """One JOINT (or ROOT) block after its name, children included."""
    if len(out["names"]) >= MAX_BVH_JOINTS:
        raise tok.error(f"more than {MAX_BVH_JOINTS} joints")
    j = len(out["names"])
    out["names"].append(name)
    out["parents"].append(parent)
    out["ends"].append([])
    tok.expect("{")
    tok.expect("OFFSET")
    out["offsets"].append([tok.number(f"joint {name!r}: OFFSET") for _ in range(3)])
    tok.expect("CHANNELS")
    n = tok.number(f"joint {name!r}: CHANNELS")
    if n != int(n) or not 0 <= n <= 6:
        raise tok.error(f"joint {name!r}: {n:g} channels (a joint has 0 to 6)")
    chans = [tok.next(f"joint {name!r}: a channel name") for _ in range(int(n))]
    bad = [c for c in chans if c not in _CHANNELS]
    if bad or len(set(chans)) != len(chans):
        raise tok.error(f"joint {name!r}: channel {(bad or chans)[0][:40]!r} is unknown or given twice")
    out["channels"].append(chans)
    while True:
        word = tok.next(f"the end of joint {name!r}")
        if word == "}":
            return
        if word == "JOINT":
            _joint(tok, tok.name(), j, out)
        elif word == "End":
            tok.expect("Site")
            tok.expect("{")
            tok.expect("OFFSET")
            out["ends"][j].append([tok.number(f"joint {name!r}: End Site OFFSET") for _ in range(3)])
            tok.expect("}")
        else:
            raise tok.error(f"joint {name!r}: unexpected {word[:40]!r}")


def parse_bvh(text: str, source: str = "bvh") -> Bvh:
    """A :class:`Bvh` from a BVH file's text.

    Raises
    ------
    BadFileError
        not a BVH file (the reason: a missing section, a malformed joint,
        a channel that is not one, a frame count that the data does not
        match, a value that is not a finite number), no frames, or a
        frame time that is not positive.
    """
    motion = _MOTION_LINE.search(text)
    tok = _Tokens(text[: motion.start() if motion else len(text)].splitlines(), source)
    tok.expect("HIERARCHY")
    tok.expect("ROOT")
    out: dict = {"names": [], "parents": [], "offsets": [], "channels": [], "ends": []}
    _joint(tok, tok.name(), -1, out)
    if tok.i < len(tok.t):
        raise tok.error(f"unexpected {tok.t[tok.i][0][:40]!r} after the hierarchy")
    if motion is None:
        raise tok.error("no MOTION section")
    # the header's five words, then the values (parsed in one pass: an hour
    # of capture is tens of millions of them)
    words, rest_text = _split_words(text[motion.end() :], 5)
    head = _Tokens([" ".join(words)], source)
    head.expect("Frames:")
    n = head.number("Frames")
    head.expect("Frame")
    head.expect("Time:")
    dt = head.number("Frame Time")
    if n != int(n) or n < 1:
        raise BadFileError(f"{source}: the motion has no frames (Frames: {n:g})")
    if n > MAX_BVH_FRAMES:
        raise BadFileError(f"{source}: {n:g} frames (at most {MAX_BVH_FRAMES})")
    if not dt > 0:
        raise BadFileError(f"{source}: Frame Time must be > 0 s, got {dt:g}")
    c = sum(len(ch) for ch in out["channels"])
    frames = _values(rest_text, int(n), c, tok)
    if not np.isfinite(frames).all():
        row = int(np.nonzero(~np.isfinite(frames).all(axis=1))[0][0])
        raise tok.error(f"frame {row}: a value that is not a finite number")
    ends = np.full((len(out["names"]), 3), np.nan)
    for j, e in enumerate(out["ends"]):
        if e:
            ends[j] = np.mean(e, axis=0)
    return Bvh(
        out["names"],
        np.array(out["parents"], dtype=np.int64),
        np.array(out["offsets"], dtype=np.float64),
        out["channels"],
        ends,
        frames,
        float(dt),
    )


_MOTION_LINE = re.compile(r"^[ \t]*MOTION[ \t]*\r?$", re.MULTILINE)
_WORD = re.compile(r"\S+")


def _split_words(text: str, k: int) -> tuple[list, str]:
    """The first ``k`` whitespace-separated words of ``text`` and the rest."""
    words: list = []
    i = 0
    while len(words) < k:
        m = _WORD.search(text, i)
        if m is None:
            break
        words.append(m.group())
        i = m.end()
    return words, text[i:]


def _values(text: str, n: int, c: int, tok: _Tokens) -> np.ndarray:
    """(n, c) the frames' values, numbers separated by white space."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # (older numpy warns where the text does not parse to its end)
            data = np.fromstring(text, dtype=np.float64, sep=" ") if text.strip() else np.zeros(0)
    except ValueError:  # (numpy 2 refuses it)
        data = np.zeros(0)
    if data.size != n * c:  # a word that is not a number, or a wrong count: find which
        words = text.split()
        bad = next((s for s in words if not _is_number(s)), None)
        if bad is not None:
            raise tok.error(f"frame data: expected a number, got {bad[:40]!r}")
        raise tok.error(f"{n} frames of {c} channels need {n * c} values, the file has {len(words)}")
    return data.reshape(n, c)


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


# -- forward kinematics of the file -------------------------------------------
def _local(bvh: Bvh, frames) -> tuple[np.ndarray, np.ndarray]:
    """(n, j, 3, 3) each joint's rotation in its parent and (n, j, 3) its
    place there, at the rows ``frames`` of the data: the rotation channels
    multiplied in the file's order; position channels replace the offset."""
    data = bvh.frames[np.asarray(frames, dtype=np.int64)]
    n, j = data.shape[0], len(bvh.names)
    R = np.tile(np.eye(3), (n, j, 1, 1))
    T = np.tile(bvh.offsets, (n, 1, 1))
    for b, (chans, c0) in enumerate(zip(bvh.channels, bvh.channel_start())):
        for k, ch in enumerate(chans):
            axis = _AXES[ch[0]]
            if ch.endswith("position"):
                T[:, b, axis] = data[:, c0 + k]
            else:
                R[:, b] = R[:, b] @ _axis_rotations(axis, data[:, c0 + k])
    return R, T


def _axis_rotations(axis: int, degrees) -> np.ndarray:
    """(n, 3, 3) rotations about a coordinate axis."""
    a = np.radians(np.asarray(degrees, dtype=np.float64))
    c, s = np.cos(a), np.sin(a)
    M = np.tile(np.eye(3), (len(a), 1, 1))
    i, k = [(1, 2), (2, 0), (0, 1)][axis]
    M[:, i, i] = c
    M[:, k, k] = c
    M[:, i, k] = -s
    M[:, k, i] = s
    return M


def _world(bvh: Bvh, R, T) -> tuple[np.ndarray, np.ndarray]:
    """World rotations (n, j, 3, 3) and joint places (n, j, 3) from the
    local ones."""
    G = np.empty_like(R)
    P = np.empty_like(T)
    for b, p in enumerate(bvh.parents):
        if p < 0:
            G[:, b] = R[:, b]
            P[:, b] = T[:, b]
        else:
            G[:, b] = G[:, p] @ R[:, b]
            P[:, b] = P[:, p] + np.einsum("nij,nj->ni", G[:, p], T[:, b])
    return G, P


def zero_pose(bvh: Bvh) -> np.ndarray:
    """(j, 3) the joints' places with every channel 0 (the root at its offset)."""
    P = np.zeros((len(bvh.names), 3))
    for b, p in enumerate(bvh.parents):
        P[b] = bvh.offsets[b] if p < 0 else P[p] + bvh.offsets[b]
    return P


# -- the humanoid joints --------------------------------------------------------
#: the names of each limb joint (lower case, without side, namespace or separators)
_LIMB = {  # (upperleg01 ... lowerarm01: the rig's own, as `gst pose export` writes them)
    "upleg": ("upleg", "upperleg", "thigh", "hip", "femur", "uleg", "upperleg01"),
    "leg": ("leg", "lowerleg", "shin", "knee", "calf", "loleg", "tibia", "lowerleg01"),
    "foot": ("foot", "ankle"),
    "collar": ("shoulder", "collar", "clavicle", "clav"),
    "arm": ("arm", "upperarm", "uparm", "shldr", "humerus", "upperarm01"),
    "forearm": ("forearm", "lowerarm", "elbow", "loarm", "radius", "lowerarm01"),
    "hand": ("hand", "wrist"),
}
_PART = {alias: part for part, names in _LIMB.items() for alias in names}
#: the limb joints a file must have, and what they are called in errors
_REQUIRED = {"upleg": "thigh", "leg": "shin", "foot": "foot", "arm": "upper arm", "forearm": "forearm"}
#: the forms of a sided name: (pattern, whether the side comes first)
_SIDE_FORMS = (
    (re.compile(r"^(left|right)[\s_.\-]*(.+)$"), True),
    (re.compile(r"^(.+?)[\s_.\-]*(left|right)$"), False),
    (re.compile(r"^([lr])[\s_.\-]+(.+)$"), True),
    (re.compile(r"^(.+?)[\s_.\-]+([lr])$"), False),
    (re.compile(r"^.*?[\s_.\-]([lr])[\s_.\-]+(.+)$"), True),  # "Bip01 L Thigh"
    (re.compile(r"^([lr])(.+)$"), True),
)


def _plain(s: str) -> str:
    return re.sub(r"[\s_.\-]", "", s)


def _side_part(name: str):
    """``(side, part)`` of a limb joint's name ('L' or 'R', a key of
    :data:`_LIMB`), or None."""
    s = name.lower().rsplit(":", 1)[-1].strip()
    for form, side_first in _SIDE_FORMS:
        m = form.match(s)
        if not m:
            continue
        a, b = m.groups()
        side, rest = (a, b) if side_first else (b, a)
        part = _PART.get(_plain(rest))
        if part is not None:
            return ("L" if side[0] == "l" else "R"), part
    return None


def humanoid_joints(bvh: Bvh, source: str = "bvh") -> dict:
    """The file's humanoid joints: ``{"hips": j, "head": j, "spine": [j...],
    "neck": [j...], ("L"|"R", part): j}`` (the first joint of each name,
    in file order; the hips are the last joint the legs and the head
    share).  "Shoulder" names the collar where the side has an
    upper arm of another name (CMU's LeftShoulder, LeftArm), else the upper
    arm (LeftCollar, LeftShoulder, LeftElbow).

    Raises
    ------
    BadFileError
        a required joint is missing (the error lists the names looked for),
        or the limb's joints are not one chain.
    """
    found: dict = {"hips": 0}
    shoulders: dict = {}
    for j, name in enumerate(bvh.names):
        sp = _side_part(name)
        if sp is not None and j != 0:
            if sp[1] == "collar" and "shoulder" in _plain(name.lower().rsplit(":", 1)[-1]):
                shoulders.setdefault(sp[0], j)
            else:
                found.setdefault(sp, j)
        elif _plain(name.lower().rsplit(":", 1)[-1]) == "head":
            found.setdefault("head", j)
    for side, j in shoulders.items():
        found.setdefault((side, "collar" if (side, "arm") in found else "arm"), j)
    missing = [
        f"{'left' if s == 'L' else 'right'} {w}" for s in "LR" for p, w in _REQUIRED.items() if (s, p) not in found
    ]
    if "head" not in found:
        missing.insert(0, "head")
    if missing:
        raise BadFileError(
            f"{source}: not a humanoid skeleton the rig can follow: no joint for the {', '.join(missing)} "
            "(names such as Hips, Head, LeftUpLeg/LeftThigh, LeftLeg/LeftShin, LeftFoot, LeftArm/LeftUpperArm, "
            "LeftForeArm, with Right ones)"
        )
    for s in "LR":
        chain = [p for p in ("collar", "arm", "forearm", "hand") if (s, p) in found]
        chain2 = [p for p in ("upleg", "leg", "foot") if (s, p) in found]
        for parts in (chain, chain2):
            for a, b in zip(parts, parts[1:]):
                if not _descends(bvh.parents, found[(s, b)], found[(s, a)]):
                    raise BadFileError(
                        f"{source}: joint {bvh.names[found[(s, b)]]!r} does not follow {bvh.names[found[(s, a)]]!r}"
                    )
    # the hips: the last joint the legs and the head share (the root, or a
    # pelvis under a root on the floor)
    paths = [_path(bvh.parents, found[k]) for k in (("L", "upleg"), ("R", "upleg"), "head")]
    common = [j for j in paths[0] if all(j in q for q in paths[1:])]
    found["hips"] = common[-1]
    head_path = paths[2]
    path = head_path[head_path.index(found["hips"]) + 1 : -1]  # the joints between the hips and the head
    found["neck"] = [j for j in path if _plain(bvh.names[j].lower().rsplit(":", 1)[-1]).startswith("neck")]
    found["spine"] = [j for j in path if j not in found["neck"]]
    return found


def _descends(parents, j: int, ancestor: int) -> bool:
    while j >= 0:
        if j == ancestor:
            return True
        j = int(parents[j])
    return False


def _path(parents, j: int) -> list:
    """The joints from the root to ``j``, both included."""
    out = [j]
    while parents[out[-1]] >= 0:
        out.append(int(parents[out[-1]]))
    return out[::-1]


# -- retargeting ------------------------------------------------------------------
#: the rig's bone of each limb joint
_RIG_LIMB = {
    "upleg": "upperleg01",
    "leg": "lowerleg01",
    "foot": "foot",
    "collar": "clavicle",
    "arm": "upperarm01",
    "forearm": "lowerarm01",
    "hand": "wrist",
}
_RIG_SPINE = ("spine05", "spine04", "spine03", "spine02", "spine01")
_RIG_NECK = ("neck01", "neck02", "neck03")
#: each limb joint's child along the limb (what gives the bone its direction)
_NEXT = {"upleg": "leg", "leg": "foot", "collar": "arm", "arm": "forearm", "forearm": "hand"}


def _spread(joints: list, bones: tuple) -> list:
    """``(joint, bone)`` pairs: the joints spread evenly over the bones."""
    k = len(joints)
    if k == 0:
        return []
    if k == 1:
        return [(joints[0], bones[0])]
    picks = [round(i * (len(bones) - 1) / (k - 1)) for i in range(k)] if k <= len(bones) else None
    if picks is None:  # more joints than bones: the bones take evenly spread joints
        return [(joints[round(i * (k - 1) / (len(bones) - 1))], b) for i, b in enumerate(bones)]
    return [(joints[i], bones[p]) for i, p in enumerate(picks)]


def _pairs(found: dict, rig: Rig) -> list:
    """``(joint, bone index, part or None)`` of every mapped bone."""
    pairs: list[tuple[int, str, tuple | None]] = [(found["hips"], "root", None), (found["head"], "head", None)]
    pairs += [(j, b, None) for j, b in _spread(found["spine"], _RIG_SPINE)]
    pairs += [(j, b, None) for j, b in _spread(found["neck"], _RIG_NECK)]
    for s in "LR":
        for part, bone in _RIG_LIMB.items():
            if (s, part) in found:
                pairs.append((found[(s, part)], f"{bone}.{s}", (s, part)))
    missing = sorted({b for _, b, _ in pairs} - set(rig.index))
    if missing:
        raise BadParameterError(f"rig: no bone {missing[0]!r} for the motion capture to drive")
    return [(j, rig.index[b], p) for j, b, p in pairs]


def _unit(v) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if not n > 1e-12:
        raise BadParameterError("a bone of length 0")
    return np.asarray(v, dtype=np.float64) / n


def _align(u, v) -> np.ndarray:
    """The smallest rotation taking direction ``u`` to ``v``."""
    u, v = _unit(u), _unit(v)
    axis = np.cross(u, v)
    s, c = float(np.linalg.norm(axis)), float(np.dot(u, v))
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        w = np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0])
        return axis_angle_matrix(w, 180.0)
    return axis_angle_matrix(axis, math.degrees(math.atan2(s, c)))


def _subtree_mean(parents, places, ends, j: int):
    """The mean place of joint j's descendants, or of its end site where it
    has none (None: neither, or all at j; a hand whose first finger joint
    is at the wrist points along the mean of all its fingers' joints)."""
    inside = np.zeros(len(parents), dtype=bool)
    for c in range(j + 1, len(parents)):  # (parents precede children)
        inside[c] = parents[c] == j or (parents[c] > j and inside[parents[c]])
    P = places[inside]
    if not len(P) and ends is not None and np.isfinite(ends[j]).all():  # (no joint beyond: its end site)
        P = (places[j] + ends[j])[None, :]
    if not len(P):
        return None
    tip = P.mean(axis=0)
    return tip if np.linalg.norm(tip - places[j]) > 1e-9 * (1.0 + np.abs(P).max()) else None


def _body_axes(found: dict, P0) -> np.ndarray:
    """(3, 3) the file's body axes as columns (left, back, up) in its zero
    pose: up the coordinate axis nearest the hips-to-head direction (a
    zero pose is drawn upright along one of its file's axes, lying or
    standing; a skeleton's own lean, its head a little forward of its
    hips, is part of its neutral stance, as the rig's is of its A-pose),
    left from the right thigh to the left, made level."""
    try:
        up = _unit(P0[found["head"]] - P0[found["hips"]])
    except BadParameterError:
        raise BadParameterError("the head is at the hips in the zero pose: no up") from None
    k = int(np.argmax(np.abs(up)))
    up = np.eye(3)[k] * np.sign(up[k])
    left = P0[found[("L", "upleg")]] - P0[found[("R", "upleg")]]
    left = left - np.dot(left, up) * up
    try:
        left = _unit(left)
    except BadParameterError:
        raise BadParameterError("the file's thighs are at one place: no left and right") from None
    return np.stack([left, np.cross(up, left), up], axis=1)


def _world_axes(Z0, G_root0) -> np.ndarray:
    """(3, 3) the file's world axes as columns (left, back, up) at its first
    frame: up the coordinate axis nearest the root's up there, left the
    root's left made level (so the first frame faces the rig's front)."""
    up_posed = G_root0 @ Z0[:, 2]
    k = int(np.argmax(np.abs(up_posed)))
    up = np.zeros(3)
    up[k] = np.sign(up_posed[k])
    left = G_root0 @ Z0[:, 0]
    left = left - np.dot(left, up) * up
    if np.linalg.norm(left) < 1e-6:  # (the root's left straight up: its back made level instead)
        back = G_root0 @ Z0[:, 1]
        left = np.cross(back - np.dot(back, up) * up, up)
    left = _unit(left)
    return np.stack([left, np.cross(up, left), up], axis=1)


def _leg_length(P, a: int, b: int, c: int) -> float:
    return float(np.linalg.norm(P[b] - P[a]) + np.linalg.norm(P[c] - P[b]))


def _alignments(bvh: Bvh, found: dict, pairs: list, rig: Rig, C, B, source: str) -> dict:
    """Per mapped bone, the rotation from its A-pose to the file's zero
    pose (rig axes, ``C`` the file's world axes): ``B``, the turn of the
    rig's body axes onto the zero pose's (each from its hips to its head
    and from its right thigh to its left), for the hips, spine, neck and
    head; for a limb bone, ``B`` followed by the smallest turn that lays
    the bone (joint to its child) along the file's."""
    P0 = zero_pose(bvh) @ C  # the file's zero pose in the rig's axes
    ends = None if bvh.ends is None else bvh.ends @ C
    J = rig.joints()
    bone_of = {p: b for _, b, p in pairs if p is not None}
    out = {}
    for j, b, part in pairs:
        out[b] = B
        if part is None:
            continue
        side, name = part
        nxt = _NEXT.get(name)
        if nxt is not None and (side, nxt) in found:
            v = P0[found[(side, nxt)]] - P0[j]
            u = J[bone_of[(side, nxt)]] - J[b]
        else:
            tip = _subtree_mean(bvh.parents, P0, ends, j)
            rig_tip = _subtree_mean(rig.parents, J, None, b)
            if tip is None or rig_tip is None:
                del out[b]  # no direction: the bone takes its parent's alignment
                continue
            v, u = tip - P0[j], rig_tip - J[b]
        try:
            out[b] = _align(B @ u, v) @ B
        except BadParameterError:
            raise BadFileError(f"{source}: joint {bvh.names[j]!r}: its bone has length 0 in the zero pose") from None
    return out


def bvh_motion_object(
    bvh: Bvh,
    rig: Rig,
    *,
    name: str = "bvh",
    fps: float = 30.0,
    key_every: float = 0.5,
    lead_in: float = 1.0,
    ease: float = 0.5,
    start: float = 0.0,
    end: float | None = None,
    body_V=None,
    arm_gap: bool = True,
    arm_spread: float = ARM_SPREAD,
    source: str = "bvh",
) -> dict:
    """A motion object (:func:`~.spec.parse_motion`) of the file's frames
    from ``start`` to ``end`` (s; default its last) retargeted onto ``rig``
    (module notes): an A-pose keyframe at 0, the file's frames from
    ``lead_in`` at up to ``fps`` a second, a key pose every ``key_every``
    seconds of the file and at its last frame.

    A capture starts and ends in motion; the motion starts and ends at
    rest.  So the file's first and last ``ease`` seconds are played from
    and to rest (:func:`eased_times`: each twice as long, the speed rising
    and falling linearly), and the body's feet are put where the A-pose
    has them at the first frame (the capture's hips may stand lower or
    higher over its feet than the rig's).

    Raises
    ------
    BadParameterError
        a setting out of range, or no frame between ``start`` and ``end``.
    BadFileError
        not a humanoid skeleton (:func:`humanoid_joints`).
    """
    for what, x, ok in (
        ("fps", fps, 0 < fps <= 240),
        ("key_every", key_every, key_every > 0),
        ("lead_in", lead_in, lead_in > 0),
        ("ease", ease, ease >= 0),
        ("arm_spread", arm_spread, 0 <= arm_spread < 90),
        ("start", start, start >= 0),
    ):
        if not (math.isfinite(x) and ok):
            raise BadParameterError(f"{source}: {what} {x:g} is out of range")
    rows = _rows(bvh, fps, start, end, source)
    found = humanoid_joints(bvh, source)
    pairs = _pairs(found, rig)
    P0 = zero_pose(bvh)
    R, T = _local(bvh, rows)
    G, P = _world(bvh, R, T)
    try:
        Z0 = _body_axes(found, P0)
        C = _world_axes(Z0, G[0, found["hips"]])
    except BadParameterError as exc:
        raise BadFileError(f"{source}: {exc}") from None
    align = _alignments(bvh, found, pairs, rig, C, C.T @ Z0, source)
    D = np.einsum("ki,njkl,lm->njim", C, G, C)  # C^T G C: each joint's turn from its zero pose, rig axes
    rig_leg = _leg_length(rig.joints(), rig.index["upperleg01.L"], rig.index["lowerleg01.L"], rig.index["foot.L"])
    file_leg = _leg_length(P0, found[("L", "upleg")], found[("L", "leg")], found[("L", "foot")])
    if not file_leg > 0:
        raise BadFileError(f"{source}: the left leg has length 0")
    move = (P[:, found["hips"]] - P[0, found["hips"]]) @ C * (rig_leg / file_leg)
    clear = None if body_V is None or not arm_gap else arm_clearance(body_V, rig, arm_spread)
    rots = [_pose_rotations(D[k], pairs, align, rig, clear) for k in range(len(rows))]
    move[:, 2] += _floor_offset(rig, rots[0])
    t_file = (rows - rows[0]) * bvh.frame_time
    last = float(t_file[-1])
    times = lead_in + eased_times(t_file, last, ease)
    keys = _key_rows(t_file, key_every)
    mapped = sorted({b for _, b, _ in pairs})
    names = _key_names(times, sorted(keys))
    frames: list = [{"time": 0.0, "name": "a_pose", "pose": {}}]
    for k in range(len(rows)):
        pose = {rig.labels[b]: {"quaternion": _quaternion(rots[k][b])} for b in mapped}
        frame = {"time": round(float(times[k]), 6), "pose": {"rotations": pose}}
        frame["translation"] = [round(float(x), 6) for x in move[k]]
        if k in names:
            frame["name"] = names[k]
        frames.append(frame)
    frames[1]["stop"] = ease > 0 or len(rows) == 1
    return {
        "name": name,
        "description": f"motion capture {source}: {len(rows)} frames retargeted ({last:g} s from {start:g} s)",
        "duration": round(float(times[-1]), 6),
        "keyframes": frames,
    }


def _key_names(times, rows: list) -> dict:
    """``{row: "at_<time>s"}``, the time to 2 decimals, or to as many more as
    keep the names apart (key poses closer than a hundredth of a second)."""
    for digits in range(2, 7):
        names = {k: f"at_{float(times[k]):.{digits}f}s" for k in rows}
        if len(set(names.values())) == len(names):
            return names
    return {k: f"at_{float(times[k]):.6f}s_{i}" for i, k in enumerate(rows)}


def eased_times(t, length: float, ease: float) -> np.ndarray:
    """The motion times (from the first frame) of capture times ``t`` in
    ``[0, length]`` whose first and last ``ease`` seconds (at most half the
    length each) are played from and to rest: over ``2 ease`` seconds
    each, the speed rising linearly from 0 to the capture's (and falling
    back), the times in between shifted by ``ease``."""
    t = np.asarray(t, dtype=np.float64)
    r = min(float(ease), 0.5 * float(length))
    if r <= 0:
        return t.copy()
    out = t + r
    a = t < r
    out[a] = 2.0 * np.sqrt(r * t[a])
    b = t > length - r
    out[b] = length + 2.0 * r - 2.0 * np.sqrt(r * np.maximum(length - t[b], 0.0))
    return out


def _floor_offset(rig: Rig, rotations) -> float:
    """How far to raise the posed body (m) so that its lowest foot joint is
    as high as in the A-pose."""
    feet = [i for i, name in enumerate(rig.labels) if name.startswith(("foot", "toe"))]
    rest = rig.joints()[feet, 2].min()
    return float(rest - posed_bones(rig, rotations)[feet, 2, 3].min())


def _rows(bvh: Bvh, fps: float, start: float, end, source: str) -> np.ndarray:
    """The frame rows to take: from ``start`` to ``end`` (s), at most ``fps`` a second."""
    n = len(bvh.frames)
    last = (n - 1) * bvh.frame_time
    end = last if end is None else float(end)
    if not math.isfinite(end) or end < start or start > last + 1e-9:
        raise BadParameterError(f"{source}: no frame from {start:g} s to {end:g} s (the file has 0-{last:g} s)")
    step = max(1, int(round(1.0 / (fps * bvh.frame_time))))
    # (a thousandth of a frame's slack: files round their frame time)
    i0 = int(math.ceil(start / bvh.frame_time - 1e-3))
    i1 = min(n - 1, int(math.floor(end / bvh.frame_time + 1e-3)))
    rows = np.arange(i0, i1 + 1, step, dtype=np.int64)
    if rows[-1] != i1:
        rows = np.r_[rows, i1]
    return rows


def _key_rows(t, every: float) -> set:
    """The rows that are key poses: the nearest to each multiple of
    ``every`` (s), and the last."""
    t = np.asarray(t, dtype=np.float64)
    marks = np.arange(0.0, t[-1] + 0.5 * every, every)
    return {int(np.argmin(np.abs(t - x))) for x in marks} | {len(t) - 1}


def _alignment_of(rig: Rig, align: dict, b: int) -> np.ndarray:
    """Bone b's alignment, or (a limb end without a direction of its own,
    a hand without fingers) its nearest aligned ancestor's."""
    while b >= 0 and b not in align:
        b = int(rig.parents[b])
    return align[b] if b >= 0 else np.eye(3)


def _pose_rotations(D, pairs: list, align: dict, rig: Rig, clear=None) -> np.ndarray:
    """(b, 3, 3) the pose's rotation of every bone (:mod:`.kinematics`):
    each mapped bone's world turn ``D[joint] A_bone`` relative to its
    parent's; the others follow their parent.  ``clear``:
    :func:`arm_clearance`'s angles, the arms kept out of the hips."""
    world = np.empty((rig.n_bones, 3, 3))
    mapped = {b: j for j, b, _ in pairs}
    for b in range(rig.n_bones):
        p = rig.parents[b]
        if b in mapped:
            world[b] = D[mapped[b]] @ _alignment_of(rig, align, b)
        else:
            world[b] = world[p] if p >= 0 else np.eye(3)
    if clear is not None:
        _clear_arms(world, rig, clear)
    out = np.tile(np.eye(3), (rig.n_bones, 1, 1))
    for b in mapped:
        p = rig.parents[b]
        out[b] = world[b] if p < 0 else world[p].T @ world[b]
    return out


@dataclass(frozen=True)
class ArmClearance:
    """Per side, the body's width below the arm: ``width[s][i, k]`` the
    largest outward distance from the midline (m) of the body's vertices
    that no arm bone moves most (hips, thighs, torso) in the cell of depth
    ``y0 + i cell`` and height ``z0 + k cell`` of the A-pose (-inf: none)."""

    y0: float
    z0: float
    cell: float
    width: dict
    radius: dict  # per side, the arm's radius (m) at each of ARM_POINTS
    spread: float = ARM_SPREAD  # the least spread of a hanging upper arm (degrees; 0: none)

    def at(self, side: str, y: float, z: float) -> float:
        W = self.width[side]
        i = int(math.floor((y - self.y0) / self.cell))
        k = int(math.floor((z - self.z0) / self.cell))
        if not (0 <= i < W.shape[0] and 0 <= k < W.shape[1]):
            return -math.inf
        return float(W[i, k])


def arm_clearance(body_V, rig: Rig, spread: float = ARM_SPREAD) -> ArmClearance:
    """The :class:`ArmClearance` of an A-pose body (its vertices) on its rig."""
    V = np.asarray(body_V, dtype=np.float64)
    parts = np.array([q.split(".")[0] for q in body_parts(rig)])
    dom = rig.vertex_bones[np.arange(len(V)), rig.vertex_weights.argmax(axis=1)]
    keep = ~np.isin(parts[dom], ["upper_arm", "forearm", "hand"])
    y0, z0 = float(V[:, 1].min()), float(V[:, 2].min())
    shape = (int((V[:, 1].max() - y0) / ARM_CELL) + 1, int((V[:, 2].max() - z0) / ARM_CELL) + 1)
    width = {}
    for side, sign in (("L", 1.0), ("R", -1.0)):
        mine = keep & (sign * V[:, 0] > 0)
        W = np.full(shape, -np.inf)
        i = ((V[mine, 1] - y0) / ARM_CELL).astype(np.int64)
        k = ((V[mine, 2] - z0) / ARM_CELL).astype(np.int64)
        np.maximum.at(W, (i, k), sign * V[mine, 0])
        # (a cell the mesh's vertices miss takes its neighbours' width: a point
        # beside the body is judged within ARM_REACH of it in depth and height)
        width[side] = maximum_filter(W, size=2 * ARM_REACH + 1, mode="constant", cval=-np.inf)
    radius = {side: _arm_radii(V, rig, parts[dom], side) for side in "LR"}
    return ArmClearance(y0, z0, ARM_CELL, width, radius, float(spread))


def _arm_radii(V, rig: Rig, vertex_parts, side: str) -> list:
    """The arm's radius (m) at each of :data:`ARM_POINTS` in the A-pose: its
    vertices' largest distance from the forearm's line (through the elbow
    and the wrist) within 2 cm of the point along it."""
    J = rig.joints()
    el, wr = J[rig.index[f"lowerarm01.{side}"]], J[rig.index[f"wrist.{side}"]]
    axis = wr - el
    length = float(np.linalg.norm(axis))
    axis = axis / length
    arm = V[np.isin(vertex_parts, ["upper_arm", "forearm", "hand"]) & ((V[:, 0] > 0) == (side == "L"))]
    along = (arm - el) @ axis
    off = np.linalg.norm(arm - el - along[:, None] * axis, axis=1)
    out = []
    for t in ARM_POINTS:
        near = np.abs(along - t * length) < 0.02
        out.append(float(off[near].max()) if near.any() else 0.0)
    return out


def _clear_arms(world, rig: Rig, clear: ArmClearance) -> None:
    """Each hanging arm turned out from the shoulder, in place, the forearm
    and hand with it: first to the least spread ``clear.spread`` (a soft
    bound, :data:`ARM_SPREAD_SOFTNESS` wide, less as the arm swings forwards
    or back), then further where its elbow, forearm or hand is closer to
    the body below it than its radius and :data:`ARM_GAP` (or inside it;
    soft, :data:`ARM_SOFTNESS`).  The points are placed in the A-pose's axes
    by the chest's turn (the hips below it are taken as turned with it);
    where the body has no vertex at a point's depth and height (a hand in
    front of the belly) nothing is needed.  A level or raised arm is left
    as it is."""
    J = rig.joints()
    chest = world[rig.index["spine01"]]
    for side, sign in (("L", 1.0), ("R", -1.0)):
        ua, la = rig.index[f"upperarm01.{side}"], rig.index[f"lowerarm01.{side}"]
        sh = J[ua]
        elbow = chest.T @ (world[ua] @ (J[la] - sh))
        if elbow[2] >= 0:
            continue
        d = elbow / np.linalg.norm(elbow)
        spread = math.degrees(math.atan2(sign * d[0], -d[2]))
        k, lo = ARM_SPREAD_SOFTNESS, clear.spread
        turn = 0.0
        if lo > 0 and spread - lo < 30 * k:
            turn = (lo + k * math.log1p(math.exp((spread - lo) / k)) - spread) * math.cos(math.atan2(d[1], -d[2])) ** 2
        turn += math.degrees(math.atan(_hip_need(clear, side, sign, sh, chest, world, rig, turn)))
        if abs(turn) < 1e-9:
            continue
        Q = chest @ axis_angle_matrix([0.0, -sign, 0.0], turn) @ chest.T
        for b in _subtree(rig, ua):
            world[b] = Q @ world[b]


def _hip_need(clear: ArmClearance, side: str, sign: float, sh, chest, world, rig: Rig, turn: float) -> float:
    """The further turn out (as a tangent) that the arm, first turned out by
    ``turn`` degrees, needs to clear the body below it (:func:`_clear_arms`)."""
    J = rig.joints()
    ua, la = rig.index[f"upperarm01.{side}"], rig.index[f"lowerarm01.{side}"]
    Q = axis_angle_matrix([0.0, -sign, 0.0], turn)
    elbow = Q @ (chest.T @ (world[ua] @ (J[la] - sh)))
    fore = Q @ (chest.T @ (world[la] @ (J[rig.index[f"wrist.{side}"]] - J[la])))
    need = 0.0
    for t, r in zip(ARM_POINTS, clear.radius[side]):  # the elbow, the forearm, the wrist, the hand
        q = sh + elbow + t * fore
        drop = sh[2] - q[2]
        if drop < 0.1:
            continue
        deficit = clear.at(side, q[1], q[2]) + r + ARM_GAP - sign * q[0]
        if deficit > -4 * ARM_SOFTNESS:
            deficit = ARM_SOFTNESS * math.log1p(math.exp(deficit / ARM_SOFTNESS))  # (soft: 0 well clear)
            need = max(need, deficit / drop)
    return need


def _subtree(rig: Rig, b: int) -> list:
    """Bone b and every bone below it."""
    inside = np.zeros(rig.n_bones, dtype=bool)
    inside[b] = True
    for c in range(b + 1, rig.n_bones):  # (parents precede children)
        p = rig.parents[c]
        inside[c] = p >= 0 and inside[p]
    return list(np.nonzero(inside)[0])


#: the rig's axes (x left, y back, z up) in those of a written BVH file
#: (x left, y up, z to the front: CMU's), and its unit (cm)
_TO_FILE = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
_FILE_UNIT = 100.0


def bvh_text(rig: Rig, frames, frame_time: float) -> str:
    """A BVH file of the rig's skeleton (every bone, by its name; its zero
    pose the A-pose; y up, facing +z, cm) and ``frames``: a list of
    ``(rotations (b, 3, 3), translation (3,))`` as
    :func:`~.motion.sample_motion` gives them.  Each joint's channels are
    its rotation in its parent, ZXY, degrees (the root's place first)."""
    J = rig.joints()
    kids: dict = {}
    for b, p in enumerate(rig.parents.tolist()):
        kids.setdefault(p, []).append(b)
    lines = ["HIERARCHY"]

    def block(b: int, depth: int) -> None:
        pad = "\t" * depth
        p = int(rig.parents[b])
        off = _TO_FILE @ (J[b] - (J[p] if p >= 0 else 0.0)) * _FILE_UNIT
        lines.append(f"{pad}{'ROOT' if p < 0 else 'JOINT'} {rig.labels[b]}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}\tOFFSET {off[0]:.6f} {off[1]:.6f} {off[2]:.6f}")
        chans = (
            "6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
            if p < 0
            else "3 Zrotation Xrotation Yrotation"
        )
        lines.append(f"{pad}\tCHANNELS {chans}")
        for c in kids.get(b, []):
            block(c, depth + 1)
        if b not in kids:  # an end site a little beyond the joint, along its bone
            tip = off * 0.25 if p >= 0 else np.array([0.0, 10.0, 0.0])
            lines.extend([f"{pad}\tEnd Site", f"{pad}\t{{", f"{pad}\t\tOFFSET {tip[0]:.6f} {tip[1]:.6f} {tip[2]:.6f}"])
            lines.append(f"{pad}\t}}")
        lines.append(f"{pad}}}")

    for r in kids.get(-1, []):
        block(r, 0)
    lines += ["MOTION", f"Frames: {len(frames)}", f"Frame Time: {frame_time:.8f}"]
    order = [b for b in _dfs(kids)]
    for R, t in frames:
        L = np.einsum("ij,bjk,lk->bil", _TO_FILE, np.asarray(R, dtype=np.float64), _TO_FILE)
        angles = Rotation.from_matrix(L[order]).as_euler("ZXY", degrees=True)
        root = _TO_FILE @ (J[order[0]] + np.asarray(t, dtype=np.float64)) * _FILE_UNIT
        row = [f"{x:.6f}" for x in root] + [f"{x:.6f}" for x in angles.ravel()]
        lines.append(" ".join(row))
    return "\n".join(lines) + "\n"


def _dfs(kids: dict) -> list:
    """The bones in the order a BVH file lists them (depth first)."""
    out: list = []
    stack = list(reversed(kids.get(-1, [])))
    while stack:
        b = stack.pop()
        out.append(b)
        stack.extend(reversed(kids.get(b, [])))
    return out


def _quaternion(R) -> list:
    q = matrix_quaternion(R)
    return [round(float(x), 9) for x in q / np.linalg.norm(q)]
