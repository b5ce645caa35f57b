"""Filter: a body layer posed by its rig at one time of a motion, as a new layer."""

from __future__ import annotations

from gst_filters.errors import BadParameterError
from gst_filters.io.pose_files import load_motion, rig_for_body
from gst_filters.layers import add_layer, layer_label, read_layer
from gst_filters.poses.body import posed_frames
from gst_filters.poses.skinning import SKINNINGS
from gst_filters.registry import EnumParam, FloatParam, MeshParam, OpenFileParam, StringParam, register_filter
from gst_filters.self_intersection import self_intersecting_faces

NAME = "generate_posed_body"


def _time(motion, time: float, key_pose: str) -> tuple[float, str]:
    """The time the filter poses at, and its name in the layer's label."""
    if key_pose:
        for n, t, _ in motion.key_poses():
            if n == key_pose:
                return t, n
        valid = ", ".join(n for n, _, _ in motion.key_poses()) or "none"
        raise BadParameterError(
            f"filter '{NAME}': motion {motion.name!r} has no key pose {key_pose!r} (valid: {valid})"
        )
    if time < 0:
        t = motion.keyframes[-1][0]
        return t, f"t={t:g}s"
    if time > motion.duration:
        raise BadParameterError(
            f"filter '{NAME}': time {time:g} s is after the end of motion {motion.name!r} ({motion.duration:g} s)"
        )
    return time, f"t={time:g}s"


@register_filter(
    name=NAME,
    display_name="Posed Body",
    description=(
        "Poses a body layer of the sample topology (a sample body, a body of the family, a body "
        "made to measurements, a fitted scan) at one time or key pose of a motion (docs/poses.md: "
        "the library's stand, lean, sudden_stop and dance, or a motion file) and adds the posed "
        "body as a new layer. The rig is the given rig file's, the sample body's own where the "
        "layer is one, else regressed from the body family. Dual-quaternion skinning (default) "
        "keeps elbows and shoulders from collapsing. The layer's vertex quality is how far the "
        "pose moved each vertex (mm, the body's place and heading taken out). Returns the time, "
        "the rig's source and MeshLab's self-intersection test of the posed body: faces in the "
        "joints' contact areas (armpit, behind the knee) and faces where the body passes through "
        "itself, with the bones there."
    ),
    params=[
        MeshParam("body", "Body", 0, "The body layer in its A-pose (the sample topology unless a rig file is given)."),
        StringParam(
            "motion",
            "Motion",
            "stand",
            "A library motion (stand, lean, sudden_stop, dance), a .json motion file or a .bvh capture.",
        ),
        OpenFileParam(
            "motion_file",
            "MotionFile",
            "",
            "A motion file (.json) or motion capture (.bvh); empty: the Motion above.",
            extensions=(".json", ".bvh"),
        ),
        FloatParam("time", "Time", -1.0, "The time in the motion (s); negative: its last keyframe."),
        StringParam("key_pose", "KeyPose", "", "A key pose of the motion by name; empty: the Time above."),
        EnumParam("skinning", "Skinning", "dqs", "Skinning: dual-quaternion or linear blend.", values=SKINNINGS),
        OpenFileParam(
            "rig_file",
            "RigFile",
            "",
            "The body's rig (.npz); empty: the sample's or a regressed one.",
            extensions=(".npz",),
        ),
        StringParam("label", "Label", "", "Layer name (default: the body's name, the motion and the time)."),
    ],
)
def generate_posed_body(
    ms,
    *,
    body: int,
    motion: str,
    motion_file: str,
    time: float,
    key_pose: str,
    skinning: str,
    rig_file: str,
    label: str,
) -> dict:
    V, F = read_layer(ms, body, NAME, "body")
    name = layer_label(ms, body)
    rep: dict = {}
    rig = rig_for_body(V, F, f"filter '{NAME}': layer {body} ('{name}')", rig_file or None, rep)
    m = load_motion(motion_file or motion, rig=rig, body=V)
    t, when = _time(m, time, key_pose)
    (frame,) = posed_frames(V, F, rig, m, [t], method=skinning, self_intersections=self_intersecting_faces)
    si = frame["self_intersections"]
    layer = add_layer(ms, frame["V"], F, label or f"{name} {m.name or 'motion'} {when}", quality=frame["quality"])
    return {
        "layer": int(layer),
        "vertex_count": int(V.shape[0]),
        "face_count": int(F.shape[0]),
        "time": float(t),
        "rig": rep["rig"],
        "closed": bool(frame["closed"]),
        "volume_change": float(frame["volume_change"]),
        "max_displacement_mm": float(frame["quality"].max()),
        "self_intersecting_faces": int(si["faces"]),
        "joint_contact_faces": int(si["joint_contact_faces"]),
        "pass_through_faces": int(si["pass_through_faces"]),
        "pass_through_at": "; ".join(
            f"{g['bones'][0]}/{g['bones'][1]} ({g['faces']} faces)" for g in si["pass_through"]
        ),
    }
