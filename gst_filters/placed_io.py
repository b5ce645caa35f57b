"""PlacedPattern files (``.npz``) and the pattern input of the drape.

A placed pattern is saved as an uncompressed ``.npz`` with the arrays
``rest_uv, placed, faces, panel, seam_pairs`` and two JSON strings,
``panel_names`` and ``meta``.  :func:`pattern_input` turns what a user
gives the drape (a saved PlacedPattern, or a JSON pattern spec placed on
the given body) into a :class:`PlacedPattern`.
"""

from __future__ import annotations

import json
import os

import numpy as np

from .errors import BadFileError
from .kernels.pattern_mesh import PlacedPattern
from .meshio import atomic_path

__all__ = ["save_placed_pattern", "load_placed_pattern", "pattern_input"]

_ARRAYS = ("rest_uv", "placed", "faces", "panel", "seam_pairs")


def save_placed_pattern(path, p: PlacedPattern, *, overwrite: bool = False) -> None:
    """Write ``p`` to ``path`` (.npz), atomically."""
    path = os.fspath(path)
    if os.path.exists(path) and not overwrite:
        raise BadFileError(f"{path}: exists; refusing to overwrite")
    tmp = atomic_path(path)
    try:
        with open(tmp, "wb") as fh:
            np.savez(
                fh,
                **{k: np.asarray(getattr(p, k)) for k in _ARRAYS},
                panel_names=np.array(json.dumps(list(p.panel_names))),
                meta=np.array(json.dumps(p.meta, sort_keys=True)),
            )
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def load_placed_pattern(path) -> PlacedPattern:
    """Read a PlacedPattern written by :func:`save_placed_pattern`."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise BadFileError(f"{path}: no such file")
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in _ARRAYS if k not in z.files]
            if missing:
                raise BadFileError(f"{path}: not a placed pattern (missing {', '.join(missing)})")
            arrs = {k: z[k] for k in _ARRAYS}
            names = json.loads(str(z["panel_names"])) if "panel_names" in z.files else []
            meta = json.loads(str(z["meta"])) if "meta" in z.files else {}
    except (OSError, ValueError) as exc:
        raise BadFileError(f"{path}: cannot read placed pattern ({exc})") from None
    return PlacedPattern(**arrs, panel_names=names, meta=meta)


def pattern_input(path, body_V, body_F, *, edge_length_m: float = 0.015) -> PlacedPattern:
    """The PlacedPattern for a drape input file.

    ``.npz``: a saved PlacedPattern (used as is).  ``.json``: a sewing
    pattern spec (:mod:`gst_filters.kernels.patterns`), triangulated at
    ``edge_length_m`` and placed around the body.  A library style name
    (``tshirt_classic``, see ``gst pattern list``) is treated like its spec.
    """
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".npz", ".json") and not os.path.exists(path):
        from .kernels.patterns import STYLES, library_pattern, style_names
        from .kernels.patterns.place import place_pattern

        if path in STYLES:
            return place_pattern(library_pattern(path), body_V, body_F, edge_length_m)
        raise BadFileError(
            f"{path}: not a placed pattern (.npz), a pattern spec (.json) nor a library style "
            f"({', '.join(style_names())})"
        )
    if ext == ".npz":
        return load_placed_pattern(path)
    if ext == ".json":
        if not os.path.isfile(path):
            raise BadFileError(f"{path}: no such file")
        try:
            from .kernels.patterns.place import place_pattern
            from .kernels.patterns.spec import load_pattern
        except ImportError as exc:  # pragma: no cover - until the pattern library lands
            raise BadFileError(f"{path}: JSON pattern specs need the pattern library ({exc})") from None
        return place_pattern(load_pattern(path), body_V, body_F, edge_length_m)
    raise BadFileError(f"{path}: a pattern must be a placed pattern (.npz) or a pattern spec (.json)")
