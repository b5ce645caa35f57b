"""Reuse of an earlier build's drapes (``build_dataset(reuse=...)``).

A drape is taken from an earlier dataset folder instead of simulated when
every input matches: the body's bytes, the style's type, pattern
parameters and triangulation facts, the drape parameters, and the
gst_filters version that built the folder.  The drape is deterministic, so
the copy is the same bytes a new drape would write, and a recorded failure
is the same failure.  A style left out for a failure keeps no meshes: its
good drapes are reused as records only where the failure itself is reused
(the style is then left out again), and draped again where it is not.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile

import numpy as np

from gst_filters.dataset.read import _load, read_dataset, read_times
from gst_filters.drape.params import DrapeParams
from gst_filters.errors import BadFileError, BadParameterError, GSTError
from gst_filters.io.mesh import read_mesh, read_vertex_attributes, write_mesh

__all__ = ["previous_build", "find_reusable", "copy_garment"]

#: the keys of a manifest style entry that the build writes itself; every
#: other key came from the style's ``info``
_ENTRY_KEYS = {
    "type",
    "params",
    "drape",
    "garments",
    "vertices",
    "faces",
    "perturbed",
    "perturbed_drape",
    "perturbed_failed",
    "failed_bodies",
    "reasons",
    "no_perturbed",
}


def _jsonable(x):
    """``x`` as the manifest holds it (tuples become lists, and so on)."""
    return json.loads(json.dumps(x))


def previous_build(root, generator: str, bodies: list) -> dict:
    """An earlier dataset folder, read for reuse.

    Parameters
    ----------
    root : str or path
    generator : str
        this build's ``build.generator``; the folder must have been built by
        the same one.
    bodies : list of BodySource
        this build's bodies.

    Returns
    -------
    dict
        ``root`` (absolute), ``manifest``, ``times`` (its ``times.json``
        styles, {} where unreadable), ``bodies`` (the names of the bodies
        that are the same bytes as this build's) and ``garments`` (the
        meshes :func:`~gst_filters.dataset.read.read_dataset` loaded).

    Raises
    ------
    BadDatasetError
        ``root`` is not a readable dataset folder.
    BadParameterError
        it was built by another generator.
    """
    root = os.path.abspath(os.fspath(root))
    ds = read_dataset(root)
    man = ds.manifest
    old = (man.get("build") or {}).get("generator")
    if old != generator:
        raise BadParameterError(
            f"{os.path.join(root, 'manifest.json')}: built by {old or 'an unknown generator'}, "
            f"not by this version ({generator}); its drapes cannot be reused"
        )
    same = {b.name for b in bodies if _same_body_bytes(root, man["bodies"].get(b.name), b)}
    try:
        times = read_times(root).get("styles", {})
    except GSTError:
        times = {}
    return {
        "root": root,
        "manifest": man,
        "times": times if isinstance(times, dict) else {},
        "bodies": same,
        "garments": ds.garments,
    }


def _same_body_bytes(root: str, entry, body) -> bool:
    """Whether the folder's body file (manifest ``entry``) is the bytes this
    build writes for ``body``."""
    if not isinstance(entry, dict):
        return False
    with open(os.path.join(root, entry["file"]), "rb") as fh:
        have = fh.read()
    if body.file is not None:
        with open(body.file, "rb") as fh:
            return fh.read() == have
    with tempfile.TemporaryDirectory() as d:  # a scratch file, to compare its bytes
        write_mesh(os.path.join(d, "b.ply"), body.V, body.F)
        with open(os.path.join(d, "b.ply"), "rb") as fh:
            return fh.read() == have


def find_reusable(previous: list[dict], styles: list, todo: list) -> dict[int, dict]:
    """The jobs of ``todo`` that are taken from earlier builds instead of draped.

    Parameters
    ----------
    previous : list of dict
        :func:`previous_build` of each folder; a job is taken from the first
        that has it.
    styles : list of StyleSource
    todo : list of DrapeJob

    Returns
    -------
    dict job index -> summary
        what :func:`~gst_filters.dataset.jobs.run_job` would return, with
        ``src`` the garment file to copy (None: a record without a mesh, the
        good drape of a style that is left out again).
    """
    found = {}
    for i, j in enumerate(todo):
        for prev in previous:
            r = _reusable(prev, styles[j.style], j.body, j.kind, j.params)
            if r is not None:
                found[i] = r
                break
    # the styles left out again whatever is draped: a drape (not the
    # perturbed one, whose failure leaves the style in) reused as a
    # failure, as the drape is deterministic
    out_again = {todo[i].style for i, r in found.items() if r["status"] != "ok" and todo[i].kind == "drape"}
    # a good drape without its mesh is taken only where its style is left
    # out again; elsewhere its mesh is needed now and was not kept
    return {
        i: r
        for i, r in found.items()
        if not (r["status"] == "ok" and r["src"] is None and todo[i].style not in out_again)
    }


def _previous_entry(man: dict, style):
    """The manifest entry of ``style`` (kept or failed) where its type,
    pattern parameters and triangulation facts are this build's, else None."""
    entry = man["styles"].get(style.name)
    if not isinstance(entry, dict):
        entry = (man.get("failed") or {}).get(style.name)
    if not isinstance(entry, dict):
        return None
    if entry.get("type") != style.garment_type or entry.get("params") != _jsonable(style.params):
        return None
    if {k: v for k, v in entry.items() if k not in _ENTRY_KEYS} != _jsonable(style.info):
        return None
    return entry


def _reusable(previous: dict, style, body: str, kind: str, params: dict):
    """The earlier build's result of this job (what ``run_job`` returns;
    for a successful drape with ``src``, the garment file to copy), or None
    where any input differs: the body's bytes, the style's type, pattern
    parameters and triangulation facts (``info``: edge length, vertex
    counts), the drape parameters.  A failed drape is reused as a failure
    where its statistics were recorded (a step cap, a gate; not a placement
    error, which has none).  A good drape of a style left out for a failure
    on another body comes back with ``src`` None (its mesh was not kept):
    :func:`find_reusable` takes it only beside a reused failure of a drape
    of the same style on some body."""
    if body not in previous["bodies"]:
        return None
    man = previous["manifest"]
    entry = _previous_entry(man, style)
    if entry is None:
        return None
    if kind == "perturbed":
        st, rel = (entry.get("perturbed_drape") or {}).get(body), (entry.get("perturbed") or {}).get(body)
    else:
        st, rel = (entry.get("drape") or {}).get(body), (entry.get("garments") or {}).get(body)
    if not isinstance(st, dict) or not _same_params(_recorded_params(st, params), params):
        return None
    stats = {k: v for k, v in st.items() if k not in ("steps", "max_stretch")}
    # what a drape records now (the parameters in full; how it settled)
    stats["params"] = dict(params)
    stats.setdefault("settled_by", "speed" if stats.get("settled") else None)
    stats.setdefault("long_window", None)
    t = previous["times"].get(style.name) or {}
    t = (t.get("perturbed") if kind == "perturbed" else t.get("drape")) or {}
    seconds = dict(t.get(body) or {}) if isinstance(t.get(body), dict) else {}
    seconds["reused"] = True
    if st.get("status") == "failed" and isinstance(st.get("failures"), list) and st["failures"]:
        return {
            "status": "failed",
            "failures": list(st["failures"]),
            "stats": stats,
            "seconds": seconds,
            "faces_sha256": None,
        }
    if st.get("status") == "ok" and rel is None and style.name in (man.get("failed") or {}):
        # a good drape of a style that failed on another body: its mesh was
        # not kept; the build takes it only where that failure is reused too
        # (the style is left out again, so no mesh is needed)
        return {"status": "ok", "failures": [], "stats": stats, "seconds": seconds, "faces_sha256": None, "src": None}
    if st.get("status") != "ok" or not isinstance(rel, str):
        return None
    faces_sha = _garment_faces_sha(previous, style.name, body, kind, rel, st)
    if faces_sha is None:
        return None
    return {
        "status": "ok",
        "failures": [],
        "stats": stats,
        "seconds": seconds,
        "faces_sha256": faces_sha,
        "src": os.path.join(previous["root"], rel),
    }


def _garment_faces_sha(previous: dict, style: str, body: str, kind: str, rel: str, st: dict):
    """The hash of a kept garment's faces, or None where the mesh is
    unreadable or not the size its record says."""
    if kind == "perturbed":  # not among the meshes the dataset reader loaded
        try:
            V, F = _load(os.path.join(previous["root"], rel))
        except GSTError:
            return None
    else:
        V, F = previous["garments"][style][body]
    if V.shape[0] != st.get("vertices") or F.shape[0] != st.get("faces"):
        return None
    return hashlib.sha256(np.ascontiguousarray(F, dtype=np.int64).tobytes()).hexdigest()


def _same_params(recorded, params: dict) -> bool:
    """Whether a recorded drape's parameters are ``params``, compared as
    :class:`DrapeParams` (a parameter added since that build is absent from
    its record and compares at its default)."""
    if not isinstance(recorded, dict):
        return False
    try:
        rec = DrapeParams.from_dict(recorded).to_dict()
    except (GSTError, TypeError, ValueError):
        return False
    return _jsonable(rec) == _jsonable(params)


def _recorded_params(st: dict, params: dict):
    """A recorded drape's parameters to compare with ``params``.  A record
    without ``settle_long_window`` comes from a drape made without the test
    at the settle cap, which gives the same drape whatever the test's
    settings, except where the drape hit the cap: there the record is one
    without the test (window 0), which it may pass now."""
    rec = st.get("params")
    if not isinstance(rec, dict) or "settle_long_window" in rec:
        return rec
    rec = dict(rec)
    for name in ("settle_long_window", "settle_excursion"):
        if name in params:
            rec[name] = params[name]
    if _capped(st):
        rec["settle_long_window"] = 0
    return rec


def _capped(st) -> bool:
    """Whether a recorded drape, or a coarse level it started from, hit the
    settle phase's step cap."""
    while isinstance(st, dict):
        if any(str(f).startswith("did not settle within") for f in st.get("failures") or []):
            return True
        st = st.get("coarse")
    return False


def copy_garment(src: str, dst: str) -> None:
    """A reused garment written as a build writes it now (an earlier build
    may have kept more vertex attributes, or doubles): positions, faces and
    the stretch quality read back and rounded to floats as a fresh drape's
    are, so the bytes are those of a fresh drape.

    Raises
    ------
    BadFileError
        ``src`` has no stretch quality.
    """
    V, F = read_mesh(src)
    q = read_vertex_attributes(src).get("quality")
    if q is None:
        raise BadFileError(f"{src}: a dataset garment without its stretch quality")
    write_mesh(dst, V, F, quality=q, single_precision=True)
