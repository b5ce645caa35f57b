"""The library of named motions: the package's ``motions.json``
(docs/poses.md, "The motion library").

Every motion starts in the A-pose at t = 0 (a garment fitted in the A-pose
starts where it is) and names its key poses.
"""

from __future__ import annotations

import json
from importlib import resources

from gst_filters.errors import BadParameterError
from gst_filters.poses.spec import Motion, parse_motion

__all__ = ["MOTION_FILE", "MOTIONS", "motion_names", "get_motion", "parse_motions"]

#: the motion data file of the package
MOTION_FILE = "motions.json"


def parse_motions(rows, source: str = "motions") -> dict:
    """Named motions from the rows of a motion file (a list of motion
    objects, each with a unique ``name``): name -> :class:`Motion`, in the
    rows' order."""
    if not isinstance(rows, list):
        raise BadParameterError(f"{source}: expects a list of motions, got {type(rows).__name__}")
    out: dict = {}
    for i, row in enumerate(rows):
        named = isinstance(row, dict) and isinstance(row.get("name"), str) and row["name"]
        m = parse_motion(row, source=source if named else f"{source}: motion {i}")
        if not m.name:
            raise BadParameterError(f"{source}: motion {i} has no name")
        if m.name in out:
            raise BadParameterError(f"{source}: motion {m.name!r} is given twice")
        out[m.name] = m
    return out


def _load_motions() -> dict:
    """The named motions of the package's :data:`MOTION_FILE`."""
    text = resources.files(__package__).joinpath(MOTION_FILE).read_text(encoding="utf-8")
    return parse_motions(json.loads(text)["motions"], MOTION_FILE)


#: the named motions, name -> :class:`Motion`
MOTIONS = _load_motions()


def motion_names() -> list:
    """The library's motion names, in the file's order."""
    return list(MOTIONS)


def get_motion(name: str) -> Motion:
    """A library motion by name (BadParameterError naming the valid ones)."""
    if name not in MOTIONS:
        raise BadParameterError(
            f"unknown motion {name!r}; valid: {', '.join(MOTIONS)}, a motion file (.json) or motion capture (.bvh)"
        )
    return MOTIONS[name]
