"""The jobs of ``gst batch``, from a dataset folder (``docs/dataset.md``).

The folder is read and checked by :func:`gst_filters.dataset.read.read_dataset`
(every rule of the layout, every mesh read once); this module turns it into
one job per style and target body.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from gst_filters.dataset.read import read_dataset

__all__ = ["Job", "read_jobs", "batch_jobs"]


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


def batch_jobs(ds) -> list[Job]:
    """Jobs of a :class:`gst_filters.dataset.read.Dataset`: one per style and target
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
            jobs.append(Job(s, b, tuple(layers), root))
    return jobs


def read_jobs(dataset) -> list[Job]:
    """Read and check the dataset folder; return its jobs (BadDatasetError)."""
    return batch_jobs(read_dataset(dataset))
