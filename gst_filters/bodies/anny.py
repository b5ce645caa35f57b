"""Bodies from the Anny parametric human model, fitted to measurements.

Anny (NAVER LABS, Apache-2.0, MakeHuman-based; PyPI ``anny``) is an
optional dependency (``pip install .[body]``): it is only needed to *make*
bodies.  The three sample bodies are baked into ``sample_projects/bodies/``
by ``gst body build-samples`` so that everything else runs without torch.

What is taken from Anny: its default full-body topology (13,718 vertices,
27,420 triangles) in its default A-pose, of which the body shell (the
largest connected component: 13,348 vertices, 26,692 triangles) is kept
and the inner parts (the two eyes and the mouth cavity) are dropped; the
104-bone rig and its linear-blend-skinning weights, renumbered to the kept
vertices.  Anny outputs metres, z up, the figure facing -y; the body is
translated so that its feet stand on z = 0 and it is centred on x = y = 0
(the mean of its vertices at hip level).

Fitting (:func:`fit_anny_body`): a figure type is a fixed set of Anny
phenotype values and local changes (its *style*: for example a larger
``weight`` and ``stomach-pregnant-incr`` for the apple) plus four fitted
parameters (the ``height`` phenotype and the local changes
``measure-bust-circ-incr``, ``measure-waist-circ-incr``,
``measure-hips-circ-incr``), found by bounded least squares
(``scipy.optimize.least_squares``, finite-difference Jacobian) so that
:func:`~gst_filters.bodies.measure.measure_body` meets the target height,
bust, waist and hip.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.optimize import least_squares

from gst_filters.bodies.measure import largest_component, measure_body
from gst_filters.errors import BadModelError, BadParameterError

__all__ = ["PRESETS", "FIT_PARAMETERS", "AnnyBodyModel", "fit_anny_body", "fit_result"]

#: the fitted parameters: (kind, name, lower bound, upper bound)
FIT_PARAMETERS = [
    ("phenotype", "height", 0.0, 1.0),
    ("local", "measure-bust-circ-incr", -1.5, 1.5),
    ("local", "measure-waist-circ-incr", -1.5, 1.5),
    ("local", "measure-hips-circ-incr", -1.5, 1.5),
]

#: figure-type presets: target measurements (cm) and the fixed style
PRESETS: dict[str, dict[str, Any]] = {
    "banana": {
        "description": "standard straight (rectangle) figure: hip close to bust, waist moderately defined",
        "targets": {"height": 165.0, "bust": 88.0, "waist": 72.0, "hip": 94.0},
        "phenotype": {"gender": 1.0, "age": 0.5, "muscle": 0.5, "weight": 0.5, "proportions": 0.5},
        "local_changes": {},
    },
    "pear": {
        "description": "triangle figure: hip 14 cm over the banana's at the same bust and waist",
        "targets": {"height": 165.0, "bust": 88.0, "waist": 72.0, "hip": 108.0},
        "phenotype": {"gender": 1.0, "age": 0.5, "muscle": 0.5, "weight": 0.5, "proportions": 0.5},
        "local_changes": {"hip-scale-horiz-incr": 0.4, "buttocks-volume-incr": 0.4},
    },
    "apple": {
        "description": "round figure: waist 21 cm over the banana's, full bust, hip close to bust",
        "targets": {"height": 165.0, "bust": 98.0, "waist": 93.0, "hip": 100.0},
        "phenotype": {"gender": 1.0, "age": 0.5, "muscle": 0.5, "weight": 1.0, "proportions": 0.5},
        "local_changes": {"stomach-pregnant-incr": 0.7, "measure-underbust-circ-incr": 0.6},
    },
}


def _require_anny():
    try:
        import anny  # noqa: F401
        import torch  # noqa: F401
    except ImportError:
        raise BadModelError(
            "making bodies needs the optional 'body' extra: pip install 'garment-style-transfer[body]' (torch and anny)"
        ) from None
    return torch, anny


class AnnyBodyModel:
    """Anny's full-body model in its default A-pose, body shell only.

    Attributes
    ----------
    faces : (m, 3) int64
        triangles of the kept shell (shared by every body of the model).
    keep : (n_anny,) bool
        which Anny vertices form the shell.
    """

    def __init__(self):
        torch, anny = _require_anny()
        self._torch = torch
        torch.set_num_threads(max(1, min(2, torch.get_num_threads())))
        self.model = anny.Anny(local_changes="default")
        F = self.model.get_triangular_faces().cpu().numpy().astype(np.int64)
        self._F_all = F
        self.local_change_labels = list(self.model.local_change_labels)
        self.phenotype_labels = list(self.model.phenotype_labels)
        V0 = self._raw(dict(), dict())[0]
        _, self.faces, self.keep = largest_component(V0, F)

    def _raw(self, phenotype, local_changes):
        torch = self._torch
        for k in local_changes:
            if k not in self.local_change_labels:
                raise BadParameterError(f"anny: unknown local change {k!r}")
        for k in phenotype:
            if k not in self.phenotype_labels:
                raise BadParameterError(f"anny: unknown phenotype {k!r}; valid: {', '.join(self.phenotype_labels)}")
        with torch.no_grad():
            out = self.model(
                phenotype_kwargs={k: float(v) for k, v in phenotype.items()},
                local_changes_kwargs={k: float(v) for k, v in local_changes.items()},
            )
        V = out["vertices"][0].cpu().numpy().astype(np.float64)
        return V, out

    def body(self, phenotype, local_changes):
        """Shell vertices (feet on z = 0, centred) and the posed rig.

        Returns
        -------
        V : (n, 3) float64
        rig : dict of numpy arrays (see :meth:`rig`)
        """
        Vall, out = self._raw(phenotype, local_changes)
        V = Vall[self.keep]
        shift = np.array([0.0, 0.0, -V[:, 2].min()])
        V = V + shift
        H = V[:, 2].max()
        band = np.abs(V[:, 2] - 0.5 * H) < 0.02 * H
        c = V[band].mean(axis=0)
        shift2 = np.array([-c[0], -c[1], 0.0])
        V = V + shift2
        return V, self._rig(out, shift + shift2)

    def _rig(self, out, shift):
        m = self.model
        poses = out["bone_poses"][0].cpu().numpy().astype(np.float64).copy()
        poses[:, :3, 3] += shift
        new = np.cumsum(self.keep) - 1
        del new
        return {
            "bone_labels": np.array(list(m.bone_labels)),
            "bone_parents": np.asarray(m.bone_parents, dtype=np.int64),
            "bone_poses": poses,
            "vertex_bone_indices": m.vertex_bone_indices.cpu().numpy()[self.keep].astype(np.int64),
            "vertex_bone_weights": m.vertex_bone_weights.cpu().numpy()[self.keep].astype(np.float64),
        }


def fit_anny_body(model: AnnyBodyModel, preset, *, tol_cm: float = 0.2, max_nfev: int = 60):
    """Fit Anny's shape so that the body meets a preset's measurements.

    Parameters
    ----------
    model : AnnyBodyModel
    preset : dict
        with ``targets`` (height, bust, waist, hip in cm), ``phenotype`` and
        ``local_changes`` (the fixed style), as in :data:`PRESETS`.
    tol_cm : float
        stop when every measurement is within this many cm of its target.

    Returns
    -------
    dict
        ``V`` (n, 3), ``F`` (m, 3), ``rig`` (dict), ``measurements`` (cm),
        ``parameters`` (every Anny value used), ``residual_cm`` (max abs).

    Raises
    ------
    BadModelError
        the optimiser ends more than 1 cm off a target.
    """
    keys = ("height", "bust", "waist", "hip")
    target = np.array([preset["targets"][k] for k in keys], dtype=np.float64)

    def params(x):
        ph = dict(preset["phenotype"])
        lc = dict(preset["local_changes"])
        for (kind, name, _, _), v in zip(FIT_PARAMETERS, x):
            (ph if kind == "phenotype" else lc)[name] = float(v)
        return ph, lc

    cache = {}

    def evaluate(x):
        key = tuple(np.round(x, 12))
        if key not in cache:
            ph, lc = params(x)
            V, rig = model.body(ph, lc)
            meas = measure_body(V, model.faces, what="anny body")
            cache[key] = (V, rig, meas)
        return cache[key]

    def resid(x):
        meas = evaluate(x)[2]
        return np.array([meas[k] for k in keys]) - target

    x0 = np.array([0.5, 0.0, 0.0, 0.0])
    lo = np.array([p[2] for p in FIT_PARAMETERS])
    hi = np.array([p[3] for p in FIT_PARAMETERS])
    sol = least_squares(
        resid,
        x0,
        bounds=(lo, hi),
        diff_step=1e-2,
        x_scale=1.0,
        xtol=1e-6,
        ftol=1e-8,
        max_nfev=max_nfev,
    )
    x = sol.x
    r = resid(x)
    if np.abs(r).max() > 1.0:
        raise BadModelError("anny fit misses the targets by " + ", ".join(f"{k} {v:+.2f} cm" for k, v in zip(keys, r)))
    V, rig, meas = evaluate(x)
    return fit_result(model, V, rig, meas, params(x), r, sol.nfev)


def fit_result(model: AnnyBodyModel, V, rig, meas, parameters, residual, evaluations) -> dict:
    """What a fit of Anny's shape returns (:func:`fit_anny_body`,
    :func:`gst_filters.bodies.make.make_body`)."""
    ph, lc = parameters
    return {
        "V": V,
        "F": model.faces,
        "rig": rig,
        "measurements": meas,
        "parameters": {"phenotype": ph, "local_changes": lc},
        "residual_cm": float(np.abs(residual).max()),
        "evaluations": int(evaluations),
    }
