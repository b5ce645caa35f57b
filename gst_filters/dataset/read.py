"""Reader of the dataset folder (layout and rules: ``docs/dataset.md``).

    DATASET/
      manifest.json
      bodies/<body>.ply
      garments/<style>/<body>.ply

:func:`read_dataset` checks every rule of ``docs/dataset.md`` and raises
:class:`~gst_filters.errors.BadDatasetError` naming the offending file.
Meshes are read once and kept in memory (a dataset is small: a few bodies
and some tens of garments).  :func:`read_dataset_files` checks the layout
alone (the manifest, its names, every file present) without reading a
mesh: ``gst batch`` reads each job's meshes in the job, so that a bad mesh
fails the jobs that use it and the others run; the topology rules are then
checked per job (:func:`check_body_topology`, :func:`check_garment_topology`).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field

import numpy as np

from gst_filters.errors import BadDatasetError, BadFileError, BadMeshError
from gst_filters.io.mesh import read_mesh

__all__ = [
    "Dataset",
    "DatasetFiles",
    "read_dataset",
    "read_dataset_files",
    "check_body_topology",
    "check_garment_topology",
    "read_times",
    "FORMAT",
    "VERSION",
    "TIMES_FILE",
]

FORMAT = "gst-dataset"
VERSION = 1
#: optional file of wall-clock build times beside the manifest (``gst dataset build``)
TIMES_FILE = "times.json"


@dataclass
class Dataset:
    """A validated dataset folder.

    Attributes
    ----------
    root : str
    manifest : dict
        the parsed manifest (extra keys kept).
    standard_body : str
    bodies : dict name -> (V (n, 3) float64, F (m, 3) int64)
    garments : dict style -> dict body -> (V, F)
        only the files the manifest lists.
    """

    root: str
    manifest: dict
    standard_body: str
    bodies: dict = field(default_factory=dict)
    garments: dict = field(default_factory=dict)

    @property
    def styles(self) -> list[str]:
        """Style names, sorted."""
        return sorted(self.garments)

    def pairs(self, target_body: str) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
        """``(style, V_standard, V_target, F)`` for every style draped on both the
        standard body and ``target_body``, sorted by style name."""
        if target_body not in self.bodies:
            raise BadDatasetError(
                f"{os.path.join(self.root, 'manifest.json')}: no body '{target_body}'; "
                "bodies: " + ", ".join(sorted(self.bodies))
            )
        out = []
        for s in self.styles:
            g = self.garments[s]
            if target_body in g:
                VA, F = g[self.standard_body]
                VB, _ = g[target_body]
                out.append((s, VA, VB, F))
        return out


@dataclass(frozen=True)
class DatasetFiles:
    """A dataset folder's layout, checked, without its meshes.

    Attributes
    ----------
    root : str
    manifest : dict
    standard_body : str
    bodies : dict name -> path
        the path of each body's mesh file (``root`` joined with the manifest's).
    garments : dict style -> dict body -> path
    """

    root: str
    manifest: dict
    standard_body: str
    bodies: dict = field(default_factory=dict)
    garments: dict = field(default_factory=dict)

    @property
    def styles(self) -> list[str]:
        """Style names, sorted."""
        return sorted(self.garments)


def _fail(path: str, msg: str) -> BadDatasetError:
    return BadDatasetError(f"{path}: {msg}")


def _rel_file(root: str, manifest_path: str, rel, what: str) -> str:
    if not isinstance(rel, str) or not rel:
        raise _fail(manifest_path, f"{what}: file must be a non-empty relative path, got {rel!r}")
    if os.path.isabs(rel) or ".." in rel.replace("\\", "/").split("/"):
        raise _fail(manifest_path, f"{what}: path '{rel}' must be relative to the dataset folder")
    p = os.path.join(root, rel)
    if os.path.isdir(p):
        raise _fail(p, f"{what}: is a folder, not a mesh file")
    if not os.path.isfile(p):
        raise _fail(p, f"{what}: file does not exist")
    return p


def _load(path: str):
    try:
        return read_mesh(path)
    except (BadFileError, BadMeshError) as exc:
        raise BadDatasetError(str(exc)) from None


def read_dataset(root) -> Dataset:
    """Read and validate a dataset folder.

    Parameters
    ----------
    root : str or path
        the dataset folder (holding ``manifest.json``).

    Returns
    -------
    Dataset

    Raises
    ------
    BadDatasetError
        the folder or manifest is missing or breaks a rule of
        ``docs/dataset.md``; the message names the file.
    """
    files = read_dataset_files(root)
    ds = Dataset(root=files.root, manifest=files.manifest, standard_body=files.standard_body)
    ds.bodies = _read_bodies(files)
    for s in files.styles:
        ds.garments[s] = _read_style(files, s)
    return ds


def read_dataset_files(root) -> DatasetFiles:
    """Check a dataset folder's layout (``docs/dataset.md``): the manifest,
    its names, and that every mesh file it lists exists; no mesh is read.

    Raises
    ------
    BadDatasetError
        the folder or manifest is missing, or breaks a rule of the layout;
        the message names the file.
    """
    root = os.fspath(root)
    mpath = os.path.join(root, "manifest.json")
    man = _read_manifest(root, mpath)
    std = man["standard_body"]
    files = DatasetFiles(root=root, manifest=man, standard_body=std)
    for b in [std] + sorted(b for b in man["bodies"] if b != std):
        entry = man["bodies"][b]
        if not isinstance(entry, dict):
            raise _fail(mpath, f"body '{b}' must be an object with a 'file'")
        files.bodies[b] = _rel_file(root, mpath, entry.get("file"), f"body '{b}'")
    for s in sorted(man["styles"]):
        files.garments[s] = _style_files(root, mpath, s, man["styles"][s], man["bodies"], std)
    return files


def _read_json(path: str, what: str):
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except OSError as exc:
        raise _fail(path, f"cannot read {what} ({exc.strerror or exc})") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise _fail(path, f"cannot read {what} ({exc})") from None


def _read_manifest(root: str, mpath: str) -> dict:
    """The parsed manifest, its top-level keys checked (``format``,
    ``version``, ``bodies``, ``standard_body``, ``styles``)."""
    if not os.path.isdir(root):
        raise _fail(root, "dataset folder does not exist")
    if not os.path.isfile(mpath):
        raise _fail(mpath, "no manifest.json in the dataset folder")
    man = _read_json(mpath, "manifest")
    if not isinstance(man, dict):
        raise _fail(mpath, "manifest must be a JSON object")
    if man.get("format") != FORMAT:
        raise _fail(mpath, f"'format' must be '{FORMAT}', got {man.get('format')!r}")
    if man.get("version") != VERSION:
        raise _fail(mpath, f"'version' must be {VERSION}, got {man.get('version')!r}")
    bodies = man.get("bodies")
    if not isinstance(bodies, dict) or not bodies:
        raise _fail(mpath, "'bodies' must be a non-empty object")
    std = man.get("standard_body")
    if not isinstance(std, str) or std not in bodies:
        raise _fail(
            mpath,
            f"'standard_body' = {std!r} does not name an entry of 'bodies' (" + ", ".join(sorted(bodies)) + ")",
        )
    if not isinstance(man.get("styles"), dict):
        raise _fail(mpath, "'styles' must be an object")
    return man


def _differs(V, F, V0, F0) -> str | None:
    """None where ``(V, F)`` has the topology of ``(V0, F0)``; else what
    differs: the counts, or ``" (face lists differ)"`` where they agree."""
    if V.shape != V0.shape or F.shape != F0.shape or not np.array_equal(F, F0):
        return " (face lists differ)" if F.shape == F0.shape and V.shape == V0.shape else ""
    return None


def check_body_topology(path: str, body: str, standard_body: str, V, F, V0, F0) -> None:
    """BadDatasetError unless body ``body`` (file ``path``, ``V``, ``F``)
    has the topology of the standard body (``V0``, ``F0``)."""
    how = _differs(V, F, V0, F0)
    if how is not None:
        raise _fail(
            path,
            f"body '{body}' has {V.shape[0]} vertices and {F.shape[0]} faces, the "
            f"standard body '{standard_body}' has {V0.shape[0]} and {F0.shape[0]}"
            + how
            + "; all bodies must share one topology",
        )


def check_garment_topology(path: str, style: str, body: str, V, F, V0, F0) -> None:
    """BadDatasetError unless the garment of ``style`` on ``body`` (file
    ``path``, ``V``, ``F``) has the topology of the style's garment on the
    standard body (``V0``, ``F0``)."""
    how = _differs(V, F, V0, F0)
    if how is not None:
        raise _fail(
            path,
            f"style '{style}' on body '{body}' has {V.shape[0]} vertices and "
            f"{F.shape[0]} faces, on the standard body it has {V0.shape[0]} and "
            f"{F0.shape[0]}" + how + "; a style's garments must share one topology",
        )


def _read_bodies(files: DatasetFiles) -> dict:
    """The body meshes, the standard first, each other checked against it."""
    std = files.standard_body
    out: dict = {}
    for b, p in files.bodies.items():
        V, F = _load(p)
        if b != std:
            check_body_topology(p, b, std, V, F, *out[std])
        out[b] = (V, F)
    return out


def _style_files(root: str, mpath: str, s: str, entry, bodies: dict, std: str) -> dict:
    """A style's garment files by body, the standard body's first."""
    g = entry.get("garments") if isinstance(entry, dict) else None
    if not isinstance(g, dict):
        raise _fail(mpath, f"style '{s}' must have a 'garments' object")
    if std not in g:
        raise _fail(mpath, f"style '{s}' has no garment on the standard body '{std}'")
    out: dict = {}
    for b in [std] + sorted(x for x in g if x != std):
        if b not in bodies:
            raise _fail(mpath, f"style '{s}' names body '{b}', which is not in 'bodies'")
        out[b] = _rel_file(root, mpath, g[b], f"style '{s}' on body '{b}'")
    return out


def _read_style(files: DatasetFiles, s: str) -> dict:
    """A style's garment meshes by body, the standard body's first, each
    other checked against it."""
    std = files.standard_body
    meshes: dict = {}
    for b, p in files.garments[s].items():
        V, F = _load(p)
        if b != std:
            check_garment_topology(p, s, b, V, F, *meshes[std])
        meshes[b] = (V, F)
    return meshes


def read_times(root) -> dict:
    """The optional ``times.json`` of a dataset folder (``gst dataset build``
    writes it: wall-clock seconds, kept out of the deterministic manifest).

    Returns ``{}`` when the file is absent.  Layout::

        {"format": "gst-dataset-times", "version": 1,
         "styles": {"<style>": {"drape": {"<body>": {"total": 41.2, "sew": ..., ...}},
                                "perturbed": {"<standard body>": {...}}}},
         "total_seconds": ..., "jobs": ...,
         "throughput": {"drapes": 8, "reused": 0, "seconds": ..., "drapes_per_hour": ...,
                        "runner": "in-process" | "processes" | "dask", "workers": ...}}

    Raises
    ------
    BadDatasetError
        the file exists but is not a JSON object of that form.
    """
    path = os.path.join(os.fspath(root), TIMES_FILE)
    if not os.path.isfile(path):
        return {}
    t = _read_json(path, "build times")
    if not isinstance(t, dict) or not isinstance(t.get("styles", {}), dict):
        raise _fail(path, "build times must be a JSON object with a 'styles' object")
    return t
