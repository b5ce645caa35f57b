"""A user's own body (a scan) fitted onto the sample topology: the files.

:func:`fit_scan_file` reads a scan (any mesh file pymeshlab reads), the
template family (every baked body of :data:`~gst_filters.io.bodies.FAMILY_BODIES`
whose file is there, all on the sample topology) and their measurements
(from each body's facts JSON), and fits the sample topology to the scan
(:func:`gst_filters.bodies.register.fit_body_to_scan`; self-intersections
checked with MeshLab's test and untangled).  :func:`write_fitted_body`
writes the body (binary PLY, metres; vertex quality: each vertex's
distance to the scan in metres) and the fit report (JSON), each
atomically; the same scan gives the same bytes.
"""

from __future__ import annotations

import json
import os

import numpy as np

from gst_filters.bodies.measure import measure_body, mesh_topology
from gst_filters.bodies.register import fit_body_to_scan
from gst_filters.bodies.scan import normalise_scan
from gst_filters.errors import BadMeshError
from gst_filters.io.atomic import check_new_file, write_json
from gst_filters.io.bodies import FAMILY_BODIES, load_body, sample_body_path
from gst_filters.io.mesh import read_mesh, write_mesh
from gst_filters.self_intersection import self_intersecting_faces

__all__ = [
    "template_bodies",
    "fit_scan_file",
    "fit_scan_arrays",
    "closed_scan",
    "default_report_path",
    "write_fitted_body",
]


def template_bodies(names=None):
    """The template family: the baked bodies, on one topology.

    Parameters
    ----------
    names : sequence of str, optional
        family body names (default: every one of ``FAMILY_BODIES`` whose
        mesh file exists).

    Returns
    -------
    T : (k, n, 3) float64
    faces : (m, 3) int64
    measurements : list of dict
        each body's measurements (cm), from its facts JSON where it has
        one, else measured.
    names : tuple of str
    """
    if names is None:
        names = tuple(n for n in FAMILY_BODIES if sample_body_path(n).is_file())
    if not names:
        raise BadMeshError("no template bodies: sample_projects/bodies holds none (run `gst body build-samples`)")
    Vs, meas, faces = [], [], None
    for name in names:
        if faces is None:  # the first is checked as a body; the others against it
            V, F = load_body(name)
            faces = F
        else:
            V, F = read_mesh(sample_body_path(name))
        if not np.array_equal(F, faces):
            raise BadMeshError(f"template body {name!r} is not on the topology of {names[0]!r}")
        Vs.append(V)
        facts = sample_body_path(name, "json")
        if facts.is_file():
            with open(facts, encoding="utf-8") as fh:
                meas.append(json.load(fh)["measurements_cm"])
        else:
            meas.append(measure_body(V, F, what=name))
    assert faces is not None
    return np.stack(Vs), faces, meas, tuple(names)


def fit_scan_arrays(V, F, *, units=None, up=None, names=None, what: str = "scan"):
    """:func:`fit_scan_file` on a scan's arrays.  The scan is checked
    (:func:`~gst_filters.bodies.scan.normalise_scan`'s tests) before the
    template family is read."""
    normalise_scan(V, F, units=units, up=up, what=what)
    T, faces, meas, used = template_bodies(names)
    V_fit, distance, report = fit_body_to_scan(
        V,
        F,
        T,
        faces,
        units=units,
        up=up,
        template_measurements=meas,
        self_intersections=self_intersecting_faces,
        what=what,
    )
    report["template_names"] = list(used)
    return V_fit, faces, distance, report


def fit_scan_file(path, *, units=None, up=None, names=None):
    """Fit the sample topology to the scan in file ``path``.

    Parameters
    ----------
    units : {"m", "cm", "mm"} or None
        the scan's units (None: detected from its height).
    up : {"z", "y"} or None
        its up axis (None: detected).
    names : sequence of str, optional
        the template bodies (default: :func:`template_bodies`).

    Returns
    -------
    V : (n, 3) float64, faces : (m, 3) int64
        the fitted body (metres, z up, facing -y, on the sample topology).
    distance : (n,) float64
        each vertex's distance to the scan (metres).
    report : dict
        :func:`~gst_filters.bodies.register.fit_body_to_scan`'s report,
        ``source`` (the path as given) and ``template_names``.

    Raises
    ------
    BadFileError
        an unreadable file.
    BadMeshError, BadParameterError
        a mesh that is not a standing body; an unknown unit or axis.
    """
    src = os.fspath(path)
    V, F = read_mesh(src)
    V_fit, faces, distance, report = fit_scan_arrays(V, F, units=units, up=up, names=names, what=src)
    report["source"] = src
    return V_fit, faces, distance, report


def default_report_path(body_path) -> str:
    """``BODY.fit.json`` beside ``BODY.ply`` (the body's name without its
    extension, then ``.fit.json``)."""
    root, _ = os.path.splitext(os.fspath(body_path))
    return root + ".fit.json"


def write_fitted_body(path, V, faces, distance, report: dict, report_path, *, overwrite: bool = False) -> None:
    """Write the body (binary PLY, vertex quality the distance to the scan in
    metres) and its fit report (JSON, keys sorted), each atomically.

    Raises
    ------
    BadFileError
        an output exists and ``overwrite`` is False, or its folder is missing.
    """
    check_new_file(path, overwrite=overwrite)
    check_new_file(report_path, overwrite=overwrite)
    write_mesh(path, V, faces, quality=distance, overwrite=overwrite)
    write_json(report_path, report, overwrite=overwrite)


def closed_scan(V, F, *, units=None, up=None, what: str = "scan"):
    """The scan itself, for the collision step of a transfer to it: its kept
    pieces in the fitted body's frame (:func:`~gst_filters.bodies.scan.normalise_scan`)
    with its holes closed (MeshLab's Close Holes), so that it has an inside.

    Returns
    -------
    V, F : arrays, or None where the closed scan is still not closed and
        two-manifold (the transfer then resolves collisions against the
        fitted body only)
    info : dict
        ``holes`` closed, ``closed`` (bool), ``vertices``, ``faces``.
    """
    import pymeshlab

    V2, F2, rep = normalise_scan(V, F, units=units, up=up, what=what)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(np.ascontiguousarray(V2, dtype=np.float64), np.ascontiguousarray(F2, dtype=np.int32)))
    ms.meshing_close_holes(maxholesize=max(100000, 4 * int(F2.shape[0])), selfintersection=False)
    m = ms.current_mesh()
    Vc, Fc = np.asarray(m.vertex_matrix(), dtype=np.float64), np.asarray(m.face_matrix(), dtype=np.int64)
    topo = mesh_topology(Vc, Fc)
    ok = bool(topo["closed"] and topo["two_manifold"])
    info = {"holes": int(rep.get("holes", 0)), "closed": ok, "vertices": int(Vc.shape[0]), "faces": int(Fc.shape[0])}
    return (Vc, Fc, info) if ok else (None, None, info)
