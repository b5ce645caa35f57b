"""Animations: frames of meshes (a body and its garment through a motion)
rendered headless into a GIF, so a person can watch a pose sequence.

Every frame is drawn by the report's renderer
(:class:`gst_filters.evaluation.render.Scene`: matplotlib's Agg backend,
orthographic, painter's order) in one fixed view: the bounds of all frames
together, so the figure does not jump or zoom as the body moves.  Colours
given as per-vertex quality are mapped on one range over all frames
(:func:`gst_filters.geometry.colormap.quality_to_rgba`), so a value keeps
its colour.  The GIF has one palette for all frames (median cut of a few
frames side by side, no dithering), so flat areas do not flicker.

Speed: matplotlib draws about 60k triangles a second here (a 13k-vertex
body and an 18k-vertex dress, 63k triangles: about 1 s a frame at 360 x
480 pixels).  A closed mesh may be drawn without its back faces
(``cull=True``: half its triangles, which the front hides anyway), and
``max_faces`` decimates every mesh once (pymeshlab's quadric edge collapse
on the first frame, keeping a subset of the vertices, so the same
decimated faces index every frame of a mesh with one topology).

The same frames and settings give the same bytes (matplotlib's Agg and
Pillow's GIF writer are deterministic); the file is written atomically.
matplotlib (and Pillow, which it brings) is the ``report`` extra.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np
import pymeshlab
from scipy.spatial import cKDTree

from gst_filters.errors import BadMeshError, BadParameterError
from gst_filters.evaluation.render import Scene, face_colors_from_vertex, matplotlib_modules
from gst_filters.geometry.colormap import quality_to_rgba
from gst_filters.io.atomic import atomic_file, check_new_file

__all__ = ["FrameMesh", "write_animation", "decimation"]


@dataclass
class FrameMesh:
    """One mesh of a frame.

    Attributes
    ----------
    V : (n, 3) float, F : (m, 3) int
    color : (4,) RGBA, (n, 4) per-vertex RGBA in [0, 1], or (n,) per-vertex quality
    depth_bias : float
        metres the mesh is pushed back in the painter's order
        (:class:`~gst_filters.evaluation.render.Scene`; e.g. 0.02 for a body
        under a garment).
    cull : bool
        draw only the faces that face the viewer (a closed, outward-oriented mesh).
    """

    V: Any
    F: Any
    color: Any = (0.8, 0.8, 0.8, 1.0)
    depth_bias: float = 0.0
    cull: bool = False


def _as_mesh(item, where: str) -> FrameMesh:
    m = item if isinstance(item, FrameMesh) else FrameMesh(*item)
    V = np.asarray(m.V, dtype=np.float64)
    F = np.asarray(m.F, dtype=np.int64)
    if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3 or not len(F):
        raise BadMeshError(f"animation: {where}: expected (n, 3) vertices and (m, 3) faces, got {V.shape}, {F.shape}")
    if F.min() < 0 or F.max() >= len(V) or not np.isfinite(V).all():
        raise BadMeshError(f"animation: {where}: face index out of range or non-finite vertex")
    C = np.asarray(m.color, dtype=np.float64)
    if not (C.shape == (4,) or C.shape == (len(V), 4) or C.shape == (len(V),)) or not np.isfinite(C).all():
        raise BadParameterError(
            f"animation: {where}: colour must be one RGBA, (n, 4) RGBA or (n,) quality per vertex, got {C.shape}"
        )
    return FrameMesh(V, F, C, float(m.depth_bias), bool(m.cull))


def decimation(V, F, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """``(keep, F_small)``: the vertices a decimation to at most
    ``max_faces`` triangles keeps (indices into ``V``) and its faces
    (indices into ``keep``).  pymeshlab's quadric edge collapse without
    optimal placement, so every kept vertex is one of ``V``'s."""
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    if len(F) <= max_faces:
        return np.arange(len(V)), F
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=V, face_matrix=F.astype(np.int32)))
    ms.meshing_decimation_quadric_edge_collapse(
        targetfacenum=int(max_faces), optimalplacement=False, preservenormal=True, autoclean=True
    )
    m = ms.current_mesh()
    Vd = np.asarray(m.vertex_matrix(), dtype=np.float64)
    Fd = np.asarray(m.face_matrix(), dtype=np.int64).reshape(-1, 3)
    d, keep = cKDTree(V).query(Vd)
    if len(Fd) == 0 or np.max(d) > 1e-9 * max(1.0, float(np.abs(V).max())):
        raise BadMeshError("animation: the decimation moved vertices or left no faces")
    return keep.astype(np.int64), Fd


def _colors(m: FrameMesh, rng) -> np.ndarray:
    """(4,) or (m, 4) face colours of a mesh (a quality on ``rng``)."""
    C = m.color
    if C.shape == (4,):
        return C
    if C.ndim == 1:
        C = quality_to_rgba(C, rng)
    return face_colors_from_vertex(m.F, C)


def _front_faces(V, F, azimuth: float) -> np.ndarray:
    a = np.deg2rad(azimuth)
    # the view's depth axis after Scene's rotation about z: y' = sin(a) x + cos(a) y
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    return (np.sin(a) * n[:, 0] + np.cos(a) * n[:, 1]) <= 0.0


def _check(path, frames, fps, size, max_faces):
    path = os.fspath(path)
    if not path.lower().endswith(".gif"):
        raise BadParameterError(f"animation: {path}: the file must be a .gif")
    if not (np.isfinite(fps) and 0 < fps <= 100):
        raise BadParameterError(f"animation: fps must be in (0, 100], got {fps}")
    w, h = (int(s) for s in size)
    if not (16 <= w <= 4096 and 16 <= h <= 4096):
        raise BadParameterError(f"animation: size must be 16..4096 pixels a side, got {size}")
    if max_faces is not None and int(max_faces) < 4:
        raise BadParameterError(f"animation: max_faces must be >= 4, got {max_faces}")
    if not len(frames) or any(not len(f) for f in frames):
        raise BadParameterError("animation: no frames, or a frame without meshes")
    meshes = [[_as_mesh(item, f"frame {i} mesh {j}") for j, item in enumerate(f)] for i, f in enumerate(frames)]
    return path, meshes, (w, h)


def _decimate_all(meshes, max_faces: int):
    """Every mesh decimated to ``max_faces`` (once per mesh slot where the
    frames share the first frame's faces)."""
    cache: dict = {}
    out = []
    for frame in meshes:
        row = []
        for j, m in enumerate(frame):
            hit = cache.get(j)
            if hit is None or not (hit[0].shape == m.F.shape and np.array_equal(hit[0], m.F)):
                hit = (m.F, *decimation(m.V, m.F, max_faces))
                cache.setdefault(j, hit)
            _, keep, Fd = hit
            C = m.color if m.color.shape == (4,) else m.color[keep]
            row.append(FrameMesh(m.V[keep], Fd, C, m.depth_bias, m.cull))
        out.append(row)
    return out


def _bounds(meshes, azimuth: float):
    a = np.deg2rad(azimuth)
    lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
    for frame in meshes:
        for m in frame:
            x = np.cos(a) * m.V[:, 0] - np.sin(a) * m.V[:, 1]
            P = np.stack([x, m.V[:, 2]], axis=1)
            lo, hi = np.minimum(lo, P.min(axis=0)), np.maximum(hi, P.max(axis=0))
    return lo, hi


def _quality_range(meshes, quality_range):
    if quality_range is not None:
        lo, hi = (float(v) for v in quality_range)
        return lo, hi
    q = [m.color for frame in meshes for m in frame if m.color.ndim == 1]
    if not q:
        return None
    return float(min(c.min() for c in q)), float(max(c.max() for c in q))


def _render(meshes, azimuth: float, size, bounds, rng):
    """(frames, h, w, 3) uint8 pictures and the mean faces drawn a frame."""
    _, plt = matplotlib_modules()
    w, h = size
    fig = plt.figure(figsize=(w / 100.0, h / 100.0), dpi=100, facecolor="white")
    pictures, drawn = [], 0
    try:
        ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
        for frame in meshes:
            ax.clear()
            sc = Scene()
            for m in frame:
                F, C = m.F, _colors(m, rng)
                if m.cull:
                    keep = _front_faces(m.V, F, azimuth)
                    F, C = F[keep], (C if C.ndim == 1 else C[keep])
                if len(F):
                    sc.add(m.V, F, C, depth_bias=m.depth_bias)
                    drawn += len(F)
            if sc.items:
                sc.draw(ax, azimuth=azimuth, bounds=bounds)
            else:
                ax.set_axis_off()
            fig.canvas.draw()
            pictures.append(np.asarray(fig.canvas.buffer_rgba())[:, :, :3].copy())
    finally:
        plt.close(fig)
    return pictures, drawn / len(meshes)


def write_animation(
    path,
    frames,
    *,
    fps: float = 30.0,
    azimuth: float = 20.0,
    size=(360, 480),
    max_faces: int | None = None,
    quality_range=None,
    overwrite: bool = False,
) -> dict:
    """Render frames of meshes into an animated GIF (module notes).

    Parameters
    ----------
    path : str or os.PathLike
        the ``.gif`` to write.
    frames : sequence of sequences of FrameMesh or (V, F[, color[, depth_bias[, cull]]])
        each frame's meshes, drawn together (e.g. the body and its garment).
    fps : float
        frames a second (a GIF counts in hundredths of a second: 30 fps
        plays at 1/0.03 s).
    azimuth : float
        the view's rotation about the vertical axis, degrees (0: from the front).
    size : (width, height)
        pixels.
    max_faces : int, optional
        decimate every mesh to at most this many triangles.
    quality_range : (lo, hi), optional
        the colour map's range of the quality-coloured meshes (default: the
        range over all frames).
    overwrite : bool
        replace an existing file.

    Returns
    -------
    dict
        ``frames``, ``width``, ``height``, ``frame_ms`` (a frame's delay in
        the file), ``faces_per_frame`` (mean triangles drawn).

    Raises
    ------
    BadParameterError, BadMeshError
        bad settings or meshes (nothing is written).
    BadFileError
        ``path`` exists and not ``overwrite``, or its folder does not exist.
    """
    from PIL import Image

    path, meshes, size = _check(path, frames, fps, size, max_faces)
    check_new_file(path, overwrite=overwrite)
    if max_faces is not None:
        meshes = _decimate_all(meshes, int(max_faces))
    bounds = _bounds(meshes, azimuth)
    pictures, faces = _render(meshes, azimuth, size, bounds, _quality_range(meshes, quality_range))
    # one palette for all frames: median cut of up to 8 frames side by side
    pick = np.unique(np.linspace(0, len(pictures) - 1, min(8, len(pictures))).round().astype(int))
    palette = Image.fromarray(np.concatenate([pictures[i] for i in pick], axis=1)).quantize(
        colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE
    )
    images = [Image.fromarray(p).quantize(palette=palette, dither=Image.Dither.NONE) for p in pictures]
    frame_ms = int(max(20, 10 * round(100.0 / fps)))
    with atomic_file(path, overwrite=overwrite) as tmp:
        images[0].save(
            tmp, format="GIF", save_all=True, append_images=images[1:], duration=frame_ms, loop=0, optimize=False
        )
    return {
        "frames": len(images),
        "width": size[0],
        "height": size[1],
        "frame_ms": frame_ms,
        "faces_per_frame": float(faces),
    }
