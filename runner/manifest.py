"""The jobs of ``gst batch``, from a dataset folder (``docs/dataset.md``).

The folder's layout is checked first
(:func:`gst_filters.dataset.read.read_dataset_files`: the manifest, its
names, every file present), so a bad layout fails before any job; the
meshes are read by the jobs that use them, and each job checks the
dataset's topology rules for its own layers (:func:`check_job_layers`), so
a bad mesh fails those jobs alone while the others run.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from gst_filters.dataset.read import check_body_topology, check_garment_topology, read_dataset_files

__all__ = ["Job", "read_jobs", "batch_jobs", "check_job_layers"]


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
    standard_body: str = ""
    """the dataset's standard body (layer 0)"""

    @property
    def id(self) -> str:
        return f"{self.style}/{self.body}"


def batch_jobs(ds) -> list[Job]:
    """Jobs of a :class:`gst_filters.dataset.read.DatasetFiles` (or a
    :class:`~gst_filters.dataset.read.Dataset`): one per style and target
    body (every body but the standard one), sorted by style then body."""
    root = os.path.abspath(ds.root)
    man = ds.manifest
    std = ds.standard_body

    def path(rel):
        return os.path.join(root, rel)

    jobs = []
    for s in ds.styles:
        g = man["styles"][s]["garments"]
        for b in sorted(ds.bodies):
            if b == std:
                continue
            layers = [
                (f"standard_body_{std}", path(man["bodies"][std]["file"])),
                (f"target_body_{b}", path(man["bodies"][b]["file"])),
                (f"standard_garment_{s}", path(g[std])),
            ]
            if b in g:
                layers.append((f"target_garment_{s}_{b}", path(g[b])))
            jobs.append(Job(s, b, tuple(layers), root, std))
    return jobs


def read_jobs(dataset) -> list[Job]:
    """Check the dataset folder's layout; return its jobs (BadDatasetError)."""
    return batch_jobs(read_dataset_files(dataset))


def check_job_layers(ms, ids: list[int], job: Job) -> None:
    """The dataset's topology rules for a job's layers, loaded into ``ms``
    as ``ids``: the target body has the standard body's topology, the
    target garment the standard garment's.

    Raises
    ------
    BadDatasetError
        naming the file that breaks the rule (as
        :func:`gst_filters.dataset.read.read_dataset` does).
    """

    def mesh(i):
        m = ms.mesh(ids[i])
        return np.asarray(m.vertex_matrix()), np.asarray(m.face_matrix()).reshape(-1, 3)

    paths = [p for _, p in job.layers]
    check_body_topology(paths[1], job.body, job.standard_body, *mesh(1), *mesh(0))
    if len(ids) > 3:
        check_garment_topology(paths[3], job.style, job.body, *mesh(3), *mesh(2))
