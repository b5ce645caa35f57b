"""Writer of a dataset folder from meshes in memory (layout: ``docs/dataset.md``).

Used by the synthetic sample (:meth:`gst_filters.dataset.synthetic.Sample.write`)
and tests; :func:`~gst_filters.dataset.build.build_dataset` writes the
folders it drapes itself.
"""

from __future__ import annotations

import os

from gst_filters.dataset.read import FORMAT, VERSION
from gst_filters.io.atomic import write_json
from gst_filters.io.mesh import write_mesh

__all__ = ["write_dataset"]


def write_dataset(
    root,
    *,
    standard_body: str,
    bodies: dict,
    styles: dict,
    body_info: dict | None = None,
    style_info: dict | None = None,
) -> None:
    """Write a dataset folder in the documented layout, each file atomically
    (an existing file of the same name is replaced).

    Parameters
    ----------
    root : str or path
        the dataset folder (created if absent).
    standard_body : str
    bodies : dict name -> (V (n, 3) float64, F (m, 3) int64)
    styles : dict style -> dict body -> (V, F)
        each style needs a garment on ``standard_body``.
    body_info, style_info : dict name -> dict, optional
        extra manifest keys of a body or a style.
    """
    root = os.fspath(root)
    os.makedirs(os.path.join(root, "bodies"), exist_ok=True)
    body_entries: dict = {}
    style_entries: dict = {}
    man = {
        "format": FORMAT,
        "version": VERSION,
        "standard_body": standard_body,
        "bodies": body_entries,
        "styles": style_entries,
    }
    for b, (V, F) in bodies.items():
        rel = f"bodies/{b}.ply"
        write_mesh(os.path.join(root, rel), V, F, overwrite=True)
        body_entries[b] = {
            "file": rel,
            "vertices": int(V.shape[0]),
            "faces": int(F.shape[0]),
            **(body_info or {}).get(b, {}),
        }
    for s, g in styles.items():
        os.makedirs(os.path.join(root, "garments", s), exist_ok=True)
        files = {}
        for b, (V, F) in g.items():
            rel = f"garments/{s}/{b}.ply"
            write_mesh(os.path.join(root, rel), V, F, overwrite=True)
            files[b] = rel
        V0, F0 = g[standard_body]
        style_entries[s] = {
            "garments": files,
            "vertices": int(V0.shape[0]),
            "faces": int(F0.shape[0]),
            **(style_info or {}).get(s, {}),
        }
    write_json(os.path.join(root, "manifest.json"), man, overwrite=True)
