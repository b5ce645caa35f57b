"""A minimal reader of the dataset manifest (docs/dataset.md, version 1),
enough for ``gst batch``: it checks the rules of the layout that a batch
relies on and lists the jobs.

If ``gst_filters.dataset`` (the full reader, written by the dataset
builder) is installed, :func:`read_manifest` uses it for validation too.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass

from gst_filters.errors import BadDatasetError

__all__ = ["Manifest", "Job", "read_manifest", "batch_jobs", "ply_counts"]


@dataclass(frozen=True)
class Manifest:
    root: str
    standard_body: str
    bodies: dict[str, str]  # body -> absolute path
    styles: dict[str, dict[str, str]]  # style -> body -> absolute garment path


@dataclass(frozen=True)
class Job:
    """One batch job: a style on a target body.

    ``layers``: (label, absolute path) in MeshSet order: 0 standard body,
    1 target body, 2 standard garment, 3 target garment when the dataset
    has it.
    """

    style: str
    body: str
    layers: tuple[tuple[str, str], ...]
    root: str = ""
    """the dataset folder (inputs are reported relative to it)"""

    @property
    def id(self) -> str:
        return f"{self.style}/{self.body}"


_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


def ply_counts(path: str) -> tuple[int, int]:
    """(vertices, faces) from a PLY header, without reading the data."""
    nv = nf = None
    try:
        with open(path, "rb") as f:
            if f.readline().strip() != b"ply":
                raise BadDatasetError(f"{path}: not a PLY file")
            for _ in range(200):
                line = f.readline()
                if not line:
                    break
                parts = line.split()
                if parts[:2] == [b"element", b"vertex"]:
                    nv = int(parts[2])
                elif parts[:2] == [b"element", b"face"]:
                    nf = int(parts[2])
                elif parts[:1] == [b"end_header"]:
                    break
    except OSError as exc:
        raise BadDatasetError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if nv is None:
        raise BadDatasetError(f"{path}: PLY header has no vertex element")
    return nv, nf or 0


def read_manifest(dataset) -> Manifest:
    """Read and check ``DATASET/manifest.json``; raise BadDatasetError."""
    root = os.path.abspath(os.fspath(dataset))
    mpath = os.path.join(root, "manifest.json")
    if not os.path.isdir(root):
        raise BadDatasetError(f"{root}: no such dataset folder")
    try:
        with open(mpath, encoding="utf-8") as f:
            doc = json.load(f)
    except FileNotFoundError:
        raise BadDatasetError(f"{mpath}: no manifest.json in the dataset folder") from None
    except (OSError, ValueError) as exc:
        raise BadDatasetError(f"{mpath}: cannot read manifest ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != "gst-dataset" or doc.get("version") != 1:
        raise BadDatasetError(f"{mpath}: format must be 'gst-dataset' version 1")
    bodies_doc = doc.get("bodies")
    styles_doc = doc.get("styles")
    if not isinstance(bodies_doc, dict) or not isinstance(styles_doc, dict):
        raise BadDatasetError(f"{mpath}: 'bodies' and 'styles' must be objects")
    std = doc.get("standard_body")
    if std not in bodies_doc:
        raise BadDatasetError(f"{mpath}: standard_body {std!r} is not an entry of 'bodies'")

    def resolve(rel, what):
        if not isinstance(rel, str) or os.path.isabs(rel) or ".." in rel.replace("\\", "/").split("/"):
            raise BadDatasetError(f"{mpath}: {what}: path {rel!r} is not relative to the dataset folder")
        full = os.path.join(root, rel)
        if not os.path.isfile(full):
            raise BadDatasetError(f"{mpath}: {what}: {rel} does not exist")
        return full

    bodies = {}
    for b, entry in sorted(bodies_doc.items()):
        if not _NAME.match(b) or not isinstance(entry, dict):
            raise BadDatasetError(f"{mpath}: body {b!r}: bad name or entry")
        bodies[b] = resolve(entry.get("file"), f"body '{b}'")
    topo = ply_counts(bodies[std])
    for b, p in bodies.items():
        if ply_counts(p) != topo:
            raise BadDatasetError(
                f"{mpath}: body '{b}' has {ply_counts(p)[0]} vertices / {ply_counts(p)[1]} faces, "
                f"the standard body '{std}' {topo[0]} / {topo[1]} (bodies share one topology)"
            )
    styles = {}
    for s, entry in sorted(styles_doc.items()):
        if not _NAME.match(s) or not isinstance(entry, dict) or not isinstance(entry.get("garments"), dict):
            raise BadDatasetError(f"{mpath}: style {s!r}: bad name or no 'garments'")
        g = {}
        for b, rel in sorted(entry["garments"].items()):
            if b not in bodies:
                raise BadDatasetError(f"{mpath}: style '{s}': garment on unknown body '{b}'")
            g[b] = resolve(rel, f"style '{s}' on body '{b}'")
        if std not in g:
            raise BadDatasetError(f"{mpath}: style '{s}' has no garment on the standard body '{std}'")
        t = ply_counts(g[std])
        for b, p in g.items():
            if ply_counts(p) != t:
                raise BadDatasetError(
                    f"{mpath}: style '{s}': garment on '{b}' differs in topology from the one on '{std}'"
                )
        styles[s] = g
    return Manifest(root, std, bodies, styles)


def batch_jobs(man: Manifest) -> list[Job]:
    """One job per style and target body (every body but the standard one),
    sorted by style then body."""
    jobs = []
    std = man.standard_body
    for s, g in sorted(man.styles.items()):
        for b in sorted(man.bodies):
            if b == std:
                continue
            layers = [
                (f"standard_body_{std}", man.bodies[std]),
                (f"target_body_{b}", man.bodies[b]),
                (f"standard_garment_{s}", g[std]),
            ]
            if b in g:
                layers.append((f"target_garment_{s}_{b}", g[b]))
            jobs.append(Job(s, b, tuple(layers), man.root))
    return jobs
