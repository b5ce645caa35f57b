"""``gst pose ...``: the motion library and posed bodies (docs/poses.md)."""

from __future__ import annotations

import os
import time

import click

from gst_filters.errors import BadParameterError
from gst_filters.io.atomic import write_json, write_text
from gst_filters.io.bodies import load_rig
from gst_filters.io.pose_files import bvh_motion, load_motion, load_posable_body
from gst_filters.poses.body import body_parts, posed_frames, summarise_self_intersections
from gst_filters.poses.bvh import bvh_text
from gst_filters.poses.kinematics import Rig
from gst_filters.poses.library import MOTIONS
from gst_filters.poses.motion import frame_times, key_times, sample_motion
from gst_filters.poses.skinning import SKINNINGS
from gst_filters.poses.spec import parse_motion
from gst_filters.self_intersection import self_intersecting_faces
from runner.frames import FrameMesh, check_frames_folder, frame_file, keypose_file, write_frames_folder
from runner.options import check_output

__all__ = [
    "pose_group",
    "motion_source",
    "frame_reports",
    "self_intersection_lines",
    "COMMANDS",
]

#: the body every motion of the library is shown on by `gst pose list --bones`
_BONES_BODY = "banana"


@click.group("pose")
def pose_group() -> None:
    """Poses and motions: the motion library, posed bodies."""


@pose_group.command("list")
@click.option("--bones", is_flag=True, help="Also the rig's bones, by body part.")
def list_cmd(bones) -> None:
    """The motion library: each motion's name, duration, key poses and description."""
    for name, m in MOTIONS.items():
        keys = ", ".join(f"{n} ({t:g} s)" for n, t, _ in m.key_poses())
        click.echo(f"{name:12s} {m.duration:4.1f} s  {m.description}")
        click.echo(f"{'':12s} key poses: {keys}")
    if bones:
        rig = Rig.from_arrays(load_rig(_BONES_BODY))
        groups: dict = {}
        for label, part in zip(rig.labels, body_parts(rig)):
            groups.setdefault(part, []).append(label)
        click.echo(f"\nthe rig's {rig.n_bones} bones (every body of the sample topology):")
        for part, labels in groups.items():
            click.echo(f"  {part}: {' '.join(labels)}")


def motion_source(motion) -> str:
    """What the report says a motion came from: ``library`` or the file."""
    return "library" if motion in MOTIONS and not os.path.isfile(motion) else os.path.abspath(motion)


def frame_reports(frames: list, files: list) -> list:
    """The report's rows of posed frames (:func:`~gst_filters.poses.body.posed_frames`)."""
    rows = []
    for i, (f, file) in enumerate(zip(frames, files)):
        rows.append(
            {
                "index": i,
                "time": round(f["time"], 6),
                "file": file,
                "closed": f["closed"],
                "min_area_ratio": f["min_area_ratio"],
                "volume_change": f["volume_change"],
                "self_intersections": f["self_intersections"],
            }
        )
    return rows


def self_intersection_lines(summary: dict, what: str = "the body") -> list:
    """What a command prints of :func:`~gst_filters.poses.body.summarise_self_intersections`."""
    n = summary["frames"]
    lines = [
        f"self-intersections: joint contact in {summary['frames_with_joint_contact']} of {n} frames"
        + (
            " (" + ", ".join("/".join(r["parts"]) for r in summary["joint_contact"][:3]) + ")"
            if summary["joint_contact"]
            else ""
        )
    ]
    if not summary["pass_through"]:
        lines.append(f"{what} does not pass through itself")
    for r in summary["pass_through"]:
        x, y, z = r["at"]
        lines.append(
            f"{what} passes through itself at {r['bones'][0]} / {r['bones'][1]} ({r['parts'][0]} / {r['parts'][1]}) "
            f"near ({x:.3f}, {y:.3f}, {z:.3f}) m: {r['frames']} frames, "
            f"t {r['first_time']:.2f}-{r['last_time']:.2f} s, up to {r['max_faces']} faces"
        )
    return lines


@pose_group.command("body")
@click.argument("body")
@click.option(
    "--motion", required=True, help="A library motion (gst pose list), a motion file (.json) or motion capture (.bvh)."
)
@click.option("-o", "--out", required=True, type=click.Path(file_okay=False), help="The output folder.")
@click.option("--fps", type=float, default=30.0, show_default=True, help="Frames per second.")
@click.option("--skinning", type=click.Choice(list(SKINNINGS)), default="dqs", show_default=True, help="Skinning.")
@click.option(
    "--rig",
    "rig_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="The body's rig (.npz) [default: the sample's, BODY_rig.npz beside it, or regressed].",
)
@click.option("--force", is_flag=True, help="Replace an existing output folder.")
def body_cmd(body, motion, out, fps, skinning, rig_path, force) -> None:
    """Pose BODY (a family body's name or a body mesh of the sample topology)
    through a motion: OUT holds frame_NNNN.ply (vertex quality: how far the
    pose moved each vertex, mm), keypose_NAME.ply, project.mlp (one layer
    per key pose), report.json (self-intersections per frame, and where)
    and times.json."""
    t0 = time.perf_counter()
    if not 0 < fps <= 1000:
        raise BadParameterError(f"--fps must be in (0, 1000], got {fps:g}")
    inputs = [p for p in (body, rig_path, motion) if p is not None and os.path.exists(p)]
    out = check_frames_folder(out, inputs=inputs, force=force)
    rep: dict = {}
    V, F, rig = load_posable_body(body, rig_path, report=rep)
    m = load_motion(motion, rig=rig, body=V)
    times = frame_times(m, fps)
    t_load = time.perf_counter()
    frames = posed_frames(V, F, rig, m, times, method=skinning, self_intersections=self_intersecting_faces)
    keys = m.key_poses()
    key_frames = posed_frames(
        V, F, rig, m, [t for _, t, _ in keys], method=skinning, self_intersections=self_intersecting_faces
    )
    t_pose = time.perf_counter()
    files = [frame_file(i) for i in range(len(frames))]
    key_files = [keypose_file(n) for n, _, _ in keys]
    summary = summarise_self_intersections([f["self_intersections"] for f in frames], times)
    report = {
        "format": "gst-pose-body",
        "body": rep["body"],
        "vertices": int(V.shape[0]),
        "triangles": int(F.shape[0]),
        "rig": {k: v for k, v in rep.items() if k != "body"},
        "motion": {
            "name": m.name,
            "description": m.description,
            "duration": m.duration,
            "source": motion_source(motion),
            "key_times": [round(float(t), 6) for t in key_times(m)],
        },
        "fps": fps,
        "skinning": skinning,
        "quality": "each vertex's distance (mm) from where the body's place and heading alone take its A-pose place",
        "closed": all(f["closed"] for f in frames),
        "self_intersection_summary": summary,
        "frames": frame_reports(frames, files),
        "key_poses": [dict(row, name=n) for row, (n, _, _) in zip(frame_reports(key_frames, key_files), keys)],
    }
    meshes = [FrameMesh(fl, f["V"], F, f["quality"], single_precision=True) for fl, f in zip(files, frames)]
    meshes += [FrameMesh(fl, f["V"], F, f["quality"]) for fl, f in zip(key_files, key_frames)]
    timings = {"load_s": round(t_load - t0, 3), "pose_s": round(t_pose - t_load, 3)}
    write_frames_folder(out, meshes, [(n, fl) for (n, _, _), fl in zip(keys, key_files)], report, timings, force=force)
    how = {"sample": "its own", "file": f"{rep.get('rig_file')}", "regressed": "regressed from the family"}[rep["rig"]]
    click.echo(
        f"{body}: {len(frames)} frames of {m.name or motion} ({m.duration:g} s at {fps:g} fps), {len(keys)} key poses; "
        f"rig: {how}{' (nearest ' + rep['nearest'] + ')' if rep['rig'] == 'regressed' else ''}; skinning {skinning}"
    )
    for line in self_intersection_lines(summary):
        click.echo(line)
    click.echo(f"wrote {out} in {time.perf_counter() - t0:.1f} s")


@pose_group.command("convert")
@click.argument("bvh_file", type=click.Path(dir_okay=False))
@click.option(
    "--body",
    default="banana",
    show_default=True,
    help="The body whose rig the capture is retargeted onto (a family body's name or a body mesh).",
)
@click.option("--rig", "rig_path", type=click.Path(dir_okay=False), default=None, help="The body's rig (.npz).")
@click.option("-o", "--out", required=True, type=click.Path(dir_okay=False), help="The motion file to write (.json).")
@click.option("--fps", type=float, default=30.0, show_default=True, help="Keyframes a second, at most.")
@click.option("--key-every", type=float, default=0.5, show_default=True, help="A key pose every this many seconds.")
@click.option(
    "--lead-in", type=float, default=1.0, show_default=True, help="Seconds from the A-pose to the first frame."
)
@click.option("--start", type=float, default=0.0, show_default=True, help="The capture's first second taken.")
@click.option("--end", type=float, default=None, help="The capture's last second taken [default: its end].")
@click.option(
    "--ease", type=float, default=0.5, show_default=True, help="Seconds of the capture eased from and to rest."
)
@click.option(
    "--arm-spread",
    type=float,
    default=29.0,
    show_default=True,
    help="The least spread of a hanging upper arm, degrees from straight down (0: none).",
)
@click.option(
    "--no-arm-gap", "arm_gap", flag_value=False, default=True, help="Leave hanging arms as captured, into wider hips."
)
@click.option("--force", is_flag=True, help="Replace an existing output file.")
def convert_cmd(
    bvh_file, body, rig_path, out, fps, key_every, lead_in, ease, start, end, arm_spread, arm_gap, force
) -> None:
    """Retarget motion capture (BVH_FILE, a humanoid skeleton in any axes
    and units) onto the rig: a motion file (.json) that every `gst pose`
    command and the pose filters take, its keyframes and key poses there to
    be read and edited.  A .bvh file given as --motion is retargeted the
    same way, with these defaults."""
    t0 = time.perf_counter()
    if not out.lower().endswith(".json"):
        raise BadParameterError(f"{out}: a motion file must end in .json")
    out = check_output(out, force, inputs=[p for p in (bvh_file, body, rig_path) if p and os.path.exists(p)])
    V, _, rig = load_posable_body(body, rig_path)
    options = dict(fps=fps, key_every=key_every, lead_in=lead_in, ease=ease, start=start, end=end)
    options.update(arm_gap=arm_gap, arm_spread=arm_spread)
    obj = bvh_motion(bvh_file, rig, body_V=V, **options)
    m = parse_motion(obj, rig.labels, source=bvh_file)  # (what every command will read)
    write_json(out, obj, overwrite=force)
    click.echo(
        f"{bvh_file}: {len(m.keyframes) - 1} frames onto the rig of {body}, {m.duration:g} s, "
        f"{len(m.key_poses())} key poses; wrote {out} in {time.perf_counter() - t0:.1f} s"
    )


@pose_group.command("export")
@click.option("--motion", required=True, help="A library motion (gst pose list), a motion file (.json) or a .bvh file.")
@click.option("--body", default="banana", show_default=True, help="The body whose rig the motion is written on.")
@click.option("--rig", "rig_path", type=click.Path(dir_okay=False), default=None, help="The body's rig (.npz).")
@click.option("-o", "--out", required=True, type=click.Path(dir_okay=False), help="The BVH file to write (.bvh).")
@click.option("--fps", type=float, default=30.0, show_default=True, help="Frames per second.")
@click.option("--force", is_flag=True, help="Replace an existing output file.")
def export_cmd(motion, body, rig_path, out, fps, force) -> None:
    """Write a motion on a body's rig as motion capture (BVH: every bone of
    the rig by its name, the A-pose its zero pose, y up, facing +z, cm), for
    Blender, MotionBuilder or any BVH reader; `gst pose convert` reads it
    back to the same motion."""
    t0 = time.perf_counter()
    if not 0 < fps <= 1000:
        raise BadParameterError(f"--fps must be in (0, 1000], got {fps:g}")
    if not out.lower().endswith(".bvh"):
        raise BadParameterError(f"{out}: a motion capture file must end in .bvh")
    out = check_output(out, force, inputs=[p for p in (motion, body, rig_path) if p and os.path.exists(p)])
    V, _, rig = load_posable_body(body, rig_path)
    m = load_motion(motion, rig=rig, body=V)
    times = frame_times(m, fps)
    text = bvh_text(rig, sample_motion(m, rig, times), 1.0 / fps)
    write_text(out, text, overwrite=force)
    click.echo(
        f"{m.name or motion}: {len(times)} frames of {rig.n_bones} bones ({m.duration:g} s at {fps:g} fps) "
        f"on the rig of {body}; wrote {out} in {time.perf_counter() - t0:.1f} s"
    )


COMMANDS = [pose_group]
