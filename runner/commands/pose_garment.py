"""``gst pose garment``: a garment fitted on a body, through a motion.

The command belongs to the ``gst pose`` group (:mod:`runner.commands.pose`);
this module adds it and the writer of its output folder.
"""

from __future__ import annotations

import os
import time

import click

from gst_filters.errors import BadParameterError
from gst_filters.evaluation.animation import write_animation
from gst_filters.io.atomic import staging_folder, write_json, write_text
from gst_filters.io.mesh import read_mesh, write_mesh
from gst_filters.io.pose_files import load_motion, load_posable_body
from gst_filters.io.skin_weights import load_skin_weights, save_skin_weights
from gst_filters.poses.cloth import vertex_stretch
from gst_filters.poses.garment import QUALITIES, GarmentMotion, PoseClothParams, garment_in_motion
from gst_filters.self_intersection import self_intersecting_faces
from runner.commands.pose import pose_group
from runner.frames import OUTPUT_KIND, check_frames_folder
from runner.mlp import ProjectLayer, project_text

COMMANDS: list = []  # the command joins the ``pose`` group, which runner.commands.pose registers


def _write_layers(tmp: str, gm: GarmentMotion, body_F, quality: str) -> list[ProjectLayer]:
    """The frames and the key poses as PLYs (garment quality = stretch);
    the project's layers (one body and one garment a key pose)."""
    fr = gm.frames
    F = gm.cloth.F
    if quality == "full":
        os.makedirs(os.path.join(tmp, "frames"))
        for k in range(len(fr.times)):
            q = vertex_stretch(gm.cloth, fr.V[k])
            write_mesh(
                os.path.join(tmp, "frames", f"garment_{k:04d}.ply"), fr.V[k], F, quality=q, single_precision=True
            )
    layers = []
    for i, (name, k) in enumerate(sorted(fr.key.items(), key=lambda kv: (kv[1], kv[0]))):
        body = f"{i:02d}_{name}_body.ply"
        garment = f"{i:02d}_{name}_garment.ply"
        write_mesh(os.path.join(tmp, body), fr.body[k], body_F, single_precision=True)
        q = vertex_stretch(gm.cloth, fr.V[k])
        write_mesh(os.path.join(tmp, garment), fr.V[k], F, quality=q, single_precision=True)
        layers += [
            ProjectLayer(f"{name}_body", body, visible=i == 0),
            ProjectLayer(f"{name}_garment", garment, visible=i == 0),
        ]
    return layers


def _write_animation(tmp: str, gm: GarmentMotion, body_F, quality: str, fps: float) -> dict:
    """animation.gif: the body and the garment (coloured by stretch), every frame."""
    fr = gm.frames
    order = range(len(fr.times)) if quality == "full" else sorted(fr.key.values())
    frames = [
        [
            (fr.body[k], body_F, (0.78, 0.78, 0.78, 1.0)),
            (fr.V[k], gm.cloth.F, vertex_stretch(gm.cloth, fr.V[k])),
        ]
        for k in order
    ]
    return write_animation(
        os.path.join(tmp, "animation.gif"),
        frames,
        fps=fps if quality == "full" else 1.0,
        max_faces=8000,
        quality_range=(1.0, 1.1),
    )


def write_garment_motion(out: str, gm: GarmentMotion, body_F, report: dict, *, animation: bool, force: bool) -> dict:
    """The output folder: frames/ (full), the key poses, project.mlp,
    animation.gif, skin_weights.npz, report.json; times.json apart."""
    quality = report["quality"]
    times: dict = {}
    with staging_folder(out, replace=force, marker=OUTPUT_KIND) as tmp:
        a = time.perf_counter()
        layers = _write_layers(tmp, gm, body_F, quality)
        write_text(os.path.join(tmp, "project.mlp"), project_text(layers, tmp))
        save_skin_weights(os.path.join(tmp, "skin_weights.npz"), gm.weights, report["bone_labels"])
        times["write_s"] = time.perf_counter() - a
        if animation:
            a = time.perf_counter()
            report["animation"] = _write_animation(tmp, gm, body_F, quality, report["fps"])
            times["animation_s"] = time.perf_counter() - a
        body = {k: v for k, v in report.items() if k not in ("bone_labels", "times")}
        write_json(os.path.join(tmp, "report.json"), body)
        write_json(os.path.join(tmp, "times.json"), {**report.get("times", {}), **times})
    return times


def frame_report(gm: GarmentMotion) -> dict:
    """Every frame's gates, the summary and the skin weights' figures (no times)."""
    fr = gm.frames
    gates = [{k: v for k, v in g.items()} for g in fr.gates]
    out = {"summary": fr.stats, "frames": gates, "skin_weights": gm.weights.stats}
    if gm.baselines:
        out["baselines"] = {name: {"summary": b.stats, "frames": b.gates} for name, b in gm.baselines.items()}
    return out


@pose_group.command("garment")
@click.argument("garment", type=click.Path(dir_okay=False))
@click.option("--body", "body", required=True, help="The body the garment is fitted on: a sample name or a mesh.")
@click.option(
    "--motion",
    "motion",
    required=True,
    help="A motion of `gst pose list`, a motion file (.json) or motion capture (.bvh).",
)
@click.option("-o", "--out", "out", required=True, type=click.Path(file_okay=False), help="Output folder.")
@click.option(
    "--quality",
    type=click.Choice(QUALITIES),
    default="full",
    show_default=True,
    help="full: the cloth simulated through the motion; fast: skinned to the key poses, pushed out, settled.",
)
@click.option(
    "--frames", "n_frames", type=int, default=None, help="The motion in this many frames (default: 30 a second)."
)
@click.option(
    "--rig",
    "rig_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="The body's rig (.npz; default: the sample body's or BODY_rig.npz beside it).",
)
@click.option(
    "--weights",
    "weights_path",
    type=click.Path(dir_okay=False),
    default=None,
    help=(
        "The garment's skin weights (.npz of gst pose garment or the Skin Weights Transfer filter; "
        "default: carried from the body)."
    ),
)
@click.option(
    "--baselines", is_flag=True, help="fast: also the garment skinned only and skinned + pushed out, in report.json."
)
@click.option("--no-animation", is_flag=True, help="No animation.gif.")
@click.option("--force", is_flag=True, help="Replace an existing output folder.")
def garment_cmd(garment, body, motion, out, quality, n_frames, rig_path, weights_path, baselines, no_animation, force):
    """Put GARMENT, fitted on BODY in the A-pose, through a motion: the
    frames (full) or the key poses (fast) as PLYs with vertex quality =
    stretch, a MeshLab project with one layer pair a key pose, an animation
    and report.json with every frame's gates."""
    inputs = [p for p in (garment, body, motion, rig_path, weights_path) if p is not None and os.path.exists(p)]
    out = check_frames_folder(out, inputs=inputs, force=force)
    t0 = time.perf_counter()
    info: dict = {}
    bV, bF, rig = load_posable_body(body, rig_path=rig_path, report=info)
    mo = load_motion(motion, rig=rig, body=bV)
    gV, gF = read_mesh(garment)
    sw = None
    if weights_path is not None:
        sw = load_skin_weights(weights_path, n_vertices=len(gV), bone_labels=rig.labels)
    fps = PoseClothParams().fps if n_frames is None else _fps_for(mo.duration, n_frames)
    prm = PoseClothParams(fps=fps)
    t1 = time.perf_counter()
    gm = garment_in_motion(
        gV,
        gF,
        bV,
        bF,
        rig,
        mo,
        quality,
        prm,
        weights=sw,
        self_intersections=self_intersecting_faces,
        baselines=baselines and quality == "fast",
    )
    t2 = time.perf_counter()
    report = {
        "garment": os.path.basename(garment),
        "body": info,
        "motion": mo.name,
        "duration_s": mo.duration,
        "quality": quality,
        "fps": fps,
        **frame_report(gm),
        "bone_labels": rig.labels,
        "times": {"load_s": t1 - t0, "simulate_s": t2 - t1, **{f"{k}_s": v for k, v in gm.frames.seconds.items()}},
    }
    write_garment_motion(out, gm, bF, report, animation=not no_animation, force=force)
    s = gm.frames.stats
    click.echo(
        f"{quality}: {len(gm.frames.times)} frames; deepest vertex inside the body "
        f"{s['penetration_max_m'] * 1000:.2f} mm, "
        f"max stretch {s['stretch_max']:.3f}; {t2 - t1:.1f} s -> {out}"
    )


def _fps_for(duration: float, n_frames: int) -> float:
    if n_frames < 2:
        raise BadParameterError(f"frames: at least 2, got {n_frames}")
    return (n_frames - 1) / max(duration, 1e-9)
