"""Body meshes as inputs: the baked sample bodies, or a user's own mesh.

Wherever a single body is an input (a filter's file parameter, ``--body``
of a command), :func:`load_body` accepts either a sample name (``banana``,
``pear``, ``apple``: baked into ``sample_projects/bodies/``) or the path of
a mesh file (OBJ, PLY, STL, OFF: anything pymeshlab reads).  A user's body
must follow the package's body conventions: metres, z up, standing on (or
near) z = 0, facing -y; it should be one closed two-manifold component for
the signed-distance queries of the drape (:func:`load_body` reports what is
wrong and, with ``require_closed=True``, refuses an open mesh).
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from pathlib import Path

import numpy as np

from gst_filters.bodies.anny import PRESETS, AnnyBodyModel, fit_anny_body
from gst_filters.bodies.family import FAMILY, FAMILY_NAMES
from gst_filters.bodies.make import check_measurements, make_body
from gst_filters.bodies.measure import measure_body, mesh_topology, signed_volume
from gst_filters.errors import BadMeshError, BadParameterError
from gst_filters.geometry.mesh import validate_mesh
from gst_filters.io.atomic import atomic_file, check_new_file, write_json
from gst_filters.io.mesh import read_mesh, write_mesh

__all__ = [
    "SAMPLE_BODIES",
    "FAMILY_BODIES",
    "SAMPLE_BODY_DIR",
    "sample_body_path",
    "load_body",
    "load_body_info",
    "load_rig",
    "save_npz_deterministic",
]

#: names of the baked sample bodies of the sample projects
SAMPLE_BODIES = ("banana", "pear", "apple")

#: every baked body that a name reaches: the sample bodies and the rest of
#: the body family (:mod:`gst_filters.bodies.family`)
FAMILY_BODIES = FAMILY_NAMES

#: where the sample bodies live (``<checkout>/sample_projects/bodies``)
SAMPLE_BODY_DIR = Path(__file__).resolve().parents[2] / "sample_projects" / "bodies"


def sample_body_path(name: str, kind: str = "ply") -> Path:
    """Path of a sample body's mesh (``ply``), rig (``npz``) or facts (``json``)."""
    if name not in FAMILY_BODIES:
        raise BadParameterError(f"unknown sample body {name!r}; valid: {', '.join(FAMILY_BODIES)} or a mesh file")
    suffix = {"ply": ".ply", "npz": "_rig.npz", "json": ".json"}[kind]
    return SAMPLE_BODY_DIR / f"{name}{suffix}"


def load_body(path_or_name, *, require_closed: bool = True, report: dict | None = None):
    """Read a body: a sample name or a mesh file.

    Parameters
    ----------
    path_or_name : str or os.PathLike
        ``banana``, ``pear``, ``apple`` or the path of a mesh file.
    require_closed : bool
        raise when the mesh is not one closed, two-manifold, consistently
        oriented component (the drape needs an inside and an outside).
    report : dict, optional
        filled with :func:`~gst_filters.bodies.measure.mesh_topology`'s facts,
        ``volume`` (m^3) and ``source``.

    Returns
    -------
    V : (n, 3) float64
        metres, z up.
    F : (m, 3) int64
        outward-oriented triangles (an inward-oriented closed mesh is
        flipped and the report says so).

    Raises
    ------
    BadParameterError
        an unknown sample name (a string that is neither a name nor a file).
    BadFileError, BadMeshError
        unreadable file; a mesh that is not closed / two-manifold / one
        component when ``require_closed``.
    """
    src = os.fspath(path_or_name)
    if src in FAMILY_BODIES:
        path = sample_body_path(src)
        if not path.is_file():
            raise BadMeshError(f"sample body {src!r}: {path} is missing (run `gst body build-samples`)")
    else:
        path = Path(src)
        if not path.is_file():
            if os.sep not in src and "." not in src:
                raise BadParameterError(
                    f"unknown sample body {src!r}; valid: {', '.join(FAMILY_BODIES)} or a mesh file"
                )
    V, F = read_mesh(path)
    V, F = validate_mesh(V, F, str(path))
    topo = mesh_topology(V, F)
    problems = []
    if topo["components"] != 1:
        problems.append(f"{topo['components']} connected components (need 1)")
    if not topo["closed"]:
        problems.append(f"{topo['boundary_edges']} boundary edges (not closed)")
    if not topo["two_manifold"]:
        problems.append(
            f"{topo['non_manifold_edges']} non-manifold edges, {topo['non_manifold_vertices']} non-manifold vertices"
        )
    if not topo["oriented"]:
        problems.append("faces not consistently oriented")
    vol = signed_volume(V, F) if not problems else float("nan")
    flipped = False
    if not problems and vol < 0:
        F = F[:, [0, 2, 1]]
        vol = -vol
        flipped = True
    if report is not None:
        report.update(topo)
        report.update(source=str(path), volume=vol, flipped=flipped, problems=problems)
    if problems and require_closed:
        raise BadMeshError(f"{path}: body is not usable: " + "; ".join(problems))
    return V, F


def load_body_info(name: str) -> dict:
    """The facts JSON of a sample body (preset, measurements, Anny parameters)."""
    with open(sample_body_path(name, "json"), encoding="utf-8") as fh:
        return json.load(fh)


def load_rig(name: str) -> dict:
    """A sample body's skeleton and skinning weights.

    Returns
    -------
    dict
        ``bone_labels`` (b,) str, ``bone_parents`` (b,) int64 (-1 for the root),
        ``bone_poses`` (b, 4, 4) float64 (world transform of each bone in the
        body's A-pose, metres, same frame as the mesh), ``vertex_bone_indices``
        (n, 9) int64 and ``vertex_bone_weights`` (n, 9) float64 (linear blend
        skinning: each body vertex's bones and weights, summing to 1).
    """
    with np.load(sample_body_path(name, "npz"), allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def save_npz_deterministic(path, arrays: dict) -> None:
    """``np.savez_compressed`` with fixed zip timestamps (same bytes each run).

    Written atomically (:func:`gst_filters.io.atomic.atomic_file`); an
    existing file is replaced.
    """
    with atomic_file(path, overwrite=True) as tmp:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            for key in sorted(arrays):
                buf = io.BytesIO()
                np.lib.format.write_array(buf, np.asarray(arrays[key]), allow_pickle=False)
                info = zipfile.ZipInfo(key + ".npy", date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                zf.writestr(info, buf.getvalue())


def _starts(folder: Path) -> list[dict]:
    """The sample bodies' Anny parameters and measurements (their facts
    JSON in ``folder``, else the checkout's): where :func:`make_body` starts."""
    out = []
    for name in SAMPLE_BODIES:
        path = folder / f"{name}.json"
        if not path.is_file():
            path = sample_body_path(name, "json")
        if path.is_file():
            with open(path, encoding="utf-8") as fh:
                facts = json.load(fh)
            out.append({"measurements_cm": facts["measurements_cm"], **facts["anny"]})
    return out


def _fit(model, name: str, folder: Path) -> tuple[dict, dict, str]:
    """Anny's fit of one family body: (fit, targets, description)."""
    if name in PRESETS:
        preset = PRESETS[name]
        return fit_anny_body(model, preset), preset["targets"], preset["description"]
    description, targets = FAMILY[name]
    return make_body(model, targets, starts=_starts(folder)), targets, description


def body_facts(name: str, description: str, targets: dict, fit: dict) -> dict:
    """What a baked body's facts JSON holds."""
    import anny

    V, F = fit["V"], fit["F"]
    meas = measure_body(V, F, what=name)
    return {
        "name": name,
        "description": description,
        "targets_cm": targets,
        "measurements_cm": {k: round(float(v), 4) for k, v in meas.items()},
        "max_error_cm": round(max(abs(meas[k] - targets[k]) for k in targets), 6),
        "anny": {
            "version": anny.__version__,
            "phenotype": {k: round(v, 8) for k, v in fit["parameters"]["phenotype"].items()},
            "local_changes": {k: round(v, 8) for k, v in fit["parameters"]["local_changes"].items()},
        },
        "topology": mesh_topology(V, F),
        "conventions": "metres, z up, feet on z = 0, facing -y, left side at +x, A-pose",
    }


def build_sample_bodies(out_dir=None, *, names=FAMILY_BODIES, overwrite: bool = False) -> dict:
    """Fit and bake the bodies of the family with Anny (needs the ``body`` extra).

    Writes, for each name, ``NAME.ply`` (binary PLY, metres, z up, feet on
    z = 0, facing -y), ``NAME_rig.npz`` (see :func:`load_rig`) and
    ``NAME.json`` (targets, measured values, Anny parameters, topology).
    The sample bodies are fitted with their figure-type presets, the others
    from their measurements, starting from the sample bodies' parameters.

    Returns
    -------
    dict name -> facts (what the JSON holds).

    Raises
    ------
    BadParameterError
        a name that is not a family body.
    BadFileError
        an output file exists and ``overwrite`` is False.
    """
    out = Path(out_dir) if out_dir is not None else SAMPLE_BODY_DIR
    out.mkdir(parents=True, exist_ok=True)
    for name in names:
        if name not in FAMILY_BODIES:
            raise BadParameterError(f"unknown family body {name!r}; valid: {', '.join(FAMILY_BODIES)}")
        for kind in ("ply", "npz", "json"):
            check_new_file(out / sample_body_path(name, kind).name, overwrite=overwrite)
    model = AnnyBodyModel()  # a clear error where the 'body' extra is missing
    facts = {}
    for name in names:
        fit, targets, description = _fit(model, name, out)
        info = body_facts(name, description, targets, fit)
        write_mesh(out / f"{name}.ply", fit["V"], fit["F"], overwrite=True)
        save_npz_deterministic(out / f"{name}_rig.npz", fit["rig"])
        write_json(out / f"{name}.json", info, overwrite=True)
        facts[name] = info
    return facts


def made_body(targets: dict) -> tuple[dict, dict]:
    """A body from measurements (:func:`~gst_filters.bodies.make.make_body`,
    needs the ``body`` extra), started from the sample bodies' parameters:
    ``(fit, facts)``.  The measurements are checked before the body model
    is loaded."""
    tg = check_measurements(targets)
    model = AnnyBodyModel()
    fit = make_body(model, tg, starts=_starts(SAMPLE_BODY_DIR))
    info = body_facts("made", "made from measurements", tg, fit)
    info["evaluations"] = fit["evaluations"]
    return fit, info


def make_body_files(targets: dict, out, *, rig=None, facts=None, overwrite: bool = False) -> dict:
    """:func:`made_body` written to ``out`` (a binary PLY), its rig to
    ``rig`` and its facts JSON to ``facts`` where given; every output is
    checked before the work and written atomically.

    Returns
    -------
    dict
        the facts (what the JSON holds).
    """
    check_measurements(targets)
    for path in (out, rig, facts):
        if path is not None:
            check_new_file(Path(path), overwrite=overwrite)
    fit, info = made_body(targets)
    info["name"] = Path(out).stem
    write_mesh(out, fit["V"], fit["F"], overwrite=overwrite)
    if rig is not None:
        save_npz_deterministic(rig, fit["rig"])
    if facts is not None:
        write_json(facts, info, overwrite=overwrite)
    return info
