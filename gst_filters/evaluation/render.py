"""Headless renders of meshes with matplotlib's Agg backend (no GPU, no
display): the pictures of the evaluation report (the seed paper's Fig. 4:
standard, re-draped and transferred garments on their bodies, coloured by
fold curvature).

Orthographic view along +y after a rotation about the vertical axis (our
bodies face -y, z up), triangles drawn as a 2D
:class:`matplotlib.collections.PolyCollection` in painter's order (far to
near by centroid depth), each shaded two-sided by ``ambient + (1 - ambient)
|n . view|``.  Painter's order is exact for non-overlapping depth ranges
and good enough for a body under a garment at report resolution.
matplotlib is the ``report`` extra.
"""

from __future__ import annotations

import numpy as np

from gst_filters.errors import BadParameterError
from gst_filters.geometry.colormap import quality_to_rgba
from gst_filters.io.atomic import atomic_file

__all__ = ["Scene", "render_panels", "face_colors_from_vertex", "matplotlib_modules"]


def matplotlib_modules():
    """``(matplotlib, matplotlib.pyplot)`` with the Agg backend (the
    ``report`` extra; ImportError saying what to install where it is missing)."""
    try:
        import matplotlib
    except ImportError as exc:
        raise ImportError(
            "renders and plots of the report need matplotlib: pip install 'garment-style-transfer[report]'"
        ) from exc
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return matplotlib, plt


def face_colors_from_vertex(F, C) -> np.ndarray:
    """Per-face RGBA as the mean of its vertices' RGBA, (m, 4)."""
    return np.asarray(C, dtype=np.float64)[np.asarray(F)].mean(axis=1)


class Scene:
    """Meshes to be drawn together: ``add(V, F, color, depth_bias=0)`` with
    ``color`` an RGBA tuple, (m, 4) face colours or (n, 4) vertex colours.

    ``depth_bias`` (scene units) pushes a mesh back in the painter's order:
    a coarse body under a garment a few mm away has large triangles whose
    centroids can be nearer than the garment's small triangles in front of
    them; a bias of a couple of body edge lengths (e.g. 0.02 m) keeps the
    body behind the garment, and it changes nothing where the body does not
    overlap the garment on screen."""

    def __init__(self):
        self.items = []

    def add(self, V, F, color=(0.8, 0.8, 0.8, 1.0), depth_bias: float = 0.0) -> "Scene":
        V = np.asarray(V, dtype=np.float64)
        F = np.asarray(F, dtype=np.int64)
        if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3:
            raise BadParameterError(f"render: expected (n, 3) vertices and (m, 3) faces, got {V.shape} and {F.shape}")
        C = np.asarray(color, dtype=np.float64)
        if C.ndim == 1:
            C = np.broadcast_to(C, (F.shape[0], C.shape[0]))
        elif C.shape[0] == V.shape[0] and C.shape[0] != F.shape[0]:
            C = face_colors_from_vertex(F, C)
        if C.shape != (F.shape[0], 4):
            raise BadParameterError(f"render: colours must be RGBA per face or vertex, got {C.shape}")
        self.items.append((V, F, C, float(depth_bias)))
        return self

    def draw(self, ax, *, azimuth: float = 0.0, ambient: float = 0.35, bounds=None) -> None:
        """Draw on a matplotlib axes (equal aspect, no axes)."""
        from matplotlib.collections import PolyCollection

        a = np.deg2rad(azimuth)
        R = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
        polys, cols, depth = [], [], []
        for V, F, C, bias in self.items:
            P = V @ R.T
            T = P[F]  # (m, 3, 3)
            n = np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0])
            nn = np.linalg.norm(n, axis=1)
            shade = ambient + (1.0 - ambient) * np.abs(n[:, 1]) / np.where(nn > 0, nn, 1.0)
            c = C.copy()
            c[:, :3] *= shade[:, None]
            polys.append(T[:, :, [0, 2]])
            cols.append(c)
            depth.append(T[:, :, 1].mean(axis=1) + bias)
        if not polys:
            raise BadParameterError("render: the scene is empty")
        P2 = np.concatenate(polys)
        C2 = np.clip(np.concatenate(cols), 0.0, 1.0)
        order = np.argsort(-np.concatenate(depth), kind="stable")  # far (large y) first
        pc = PolyCollection(
            list(P2[order]), facecolors=C2[order], edgecolors=C2[order], linewidths=0.25, antialiased=False
        )
        ax.add_collection(pc)
        if bounds is None:
            lo, hi = P2.reshape(-1, 2).min(axis=0), P2.reshape(-1, 2).max(axis=0)
        else:
            lo, hi = bounds
        pad = 0.03 * float(np.max(hi - lo))
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
        ax.set_aspect("equal")
        ax.set_axis_off()

    def bounds(self, azimuth: float = 0.0):
        a = np.deg2rad(azimuth)
        R = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
        P = np.concatenate([item[0] for item in self.items]) @ R.T
        return P[:, [0, 2]].min(axis=0), P[:, [0, 2]].max(axis=0)


def render_panels(
    path,
    panels,
    *,
    azimuth: float = 20.0,
    panel_size=(3.2, 4.6),
    dpi: int = 110,
    title: str | None = None,
    colorbar=None,
    share_bounds: bool = True,
) -> str:
    """Render scenes side by side into a PNG.

    Parameters
    ----------
    path : str
        the PNG to write.
    panels : sequence of (caption, Scene)
    azimuth : float
        view rotation about the vertical axis (degrees; 0 = from the front).
    colorbar : (label, (lo, hi)), optional
        a colour bar of :func:`gst_filters.geometry.colormap.quality_to_rgba` under the panels.
    share_bounds : bool
        one scale for all panels (so sizes compare).

    Returns
    -------
    str : ``path``
    """
    _, plt = matplotlib_modules()
    if not panels:
        raise BadParameterError("render: no panels")
    n = len(panels)
    extra = 0.75 if colorbar else 0.0
    top = 0.75 if title else 0.45  # room for two-line captions and the title
    fig = plt.figure(figsize=(panel_size[0] * n, panel_size[1] + extra), dpi=dpi)
    try:
        bounds = None
        if share_bounds:
            bs = [sc.bounds(azimuth) for _, sc in panels]
            bounds = (np.min([b[0] for b in bs], axis=0), np.max([b[1] for b in bs], axis=0))
        for i, (cap, sc) in enumerate(panels):
            ax = fig.add_axes(
                [i / n, extra / (panel_size[1] + extra), 1.0 / n, (panel_size[1] - top) / (panel_size[1] + extra)]
            )
            sc.draw(ax, azimuth=azimuth, bounds=bounds)
            ax.set_title(cap, fontsize=9)
        if title:
            fig.suptitle(title, fontsize=10, y=0.995)
        if colorbar:
            from matplotlib.cm import ScalarMappable
            from matplotlib.colors import ListedColormap, Normalize

            label, (lo, hi) = colorbar
            cmap = ListedColormap(quality_to_rgba(np.linspace(0, 1, 256), (0, 1)))
            cax = fig.add_axes(
                [0.25, 0.55 * extra / (panel_size[1] + extra), 0.5, 0.3 * extra / (panel_size[1] + extra)]
            )
            cb = fig.colorbar(ScalarMappable(Normalize(lo, hi), cmap), cax=cax, orientation="horizontal")
            cb.set_label(label, fontsize=8)
            cb.ax.tick_params(labelsize=7)
        with atomic_file(path, overwrite=True) as tmp:
            fig.savefig(tmp, format="png", dpi=dpi, facecolor="white")
    finally:
        plt.close(fig)
    return path
