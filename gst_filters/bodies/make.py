"""A body from a customer's measurements, through the Anny body model.

:func:`make_body` finds Anny shape parameters whose body, as
:func:`~gst_filters.bodies.measure.measure_body` measures it, meets the
asked height, bust, waist and hip (cm).  The free parameters
(:data:`FREE_PARAMETERS`) are the ``height`` and ``weight`` phenotypes and
six local changes (the bust, waist, hip and underbust girths, the hip's
width, the belly); the other phenotypes stay at a female adult's defaults.
Eight parameters for four measurements: the solve prefers, among the
bodies that meet them, the one nearest its start (a regularised
least-squares step), so that the figure stays plausible.

The solve is a bounded Gauss-Newton with a Broyden-updated Jacobian
(one finite-difference Jacobian at the start, then one body evaluation a
step; ``scipy.optimize.lsq_linear`` for each bounded step), started from
the parameters of the nearest body of ``starts`` (the body family's, whose
parameters are recorded): a body evaluation costs a measurement (about
0.4 s), so the start and the cheap steps are what keep it to seconds.

:func:`check_measurements` refuses combinations outside what the model
makes before any work (a waist 60 cm over the hip, a height of 40 cm).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.optimize import lsq_linear

from gst_filters.bodies.anny import fit_result
from gst_filters.bodies.measure import measure_body
from gst_filters.errors import BadParameterError

__all__ = ["MEASUREMENTS", "RANGES", "FREE_PARAMETERS", "BASE_PHENOTYPE", "check_measurements", "make_body"]

#: the measurements a body is made to (cm), in this order
MEASUREMENTS = ("height", "bust", "waist", "hip")

#: what the model makes (cm): each measurement's range, and the waist's and
#: hip's range relative to the bust
RANGES = {
    "height": (145.0, 195.0),
    "bust": (74.0, 125.0),
    "waist": (55.0, 120.0),
    "hip": (80.0, 135.0),
    "waist - bust": (-30.0, 8.0),
    "hip - bust": (-10.0, 30.0),
}

#: the free parameters: (kind, Anny name, lower bound, upper bound, default)
FREE_PARAMETERS = (
    ("phenotype", "height", 0.0, 1.0, 0.5),
    ("phenotype", "weight", 0.0, 1.0, 0.5),
    ("local", "measure-bust-circ-incr", -1.5, 1.5, 0.0),
    ("local", "measure-waist-circ-incr", -1.5, 1.5, 0.0),
    ("local", "measure-hips-circ-incr", -1.5, 1.5, 0.0),
    ("local", "hip-scale-horiz-incr", -1.0, 1.0, 0.0),
    ("local", "stomach-pregnant-incr", -1.0, 1.0, 0.0),
    ("local", "measure-underbust-circ-incr", -1.5, 1.5, 0.0),
)

#: the phenotypes that stay fixed
BASE_PHENOTYPE = {"gender": 1.0, "age": 0.5, "muscle": 0.5, "proportions": 0.5}

#: weight (cm per unit) of a free parameter's change from its start: small,
#: so that it chooses among the bodies that meet the measurements
_REGULARISATION = 0.3
#: the first two (height, weight) are not regularised
_FREE_OF_REGULARISATION = 1


def check_measurements(targets: dict) -> dict[str, float]:
    """The asked measurements as floats, or :class:`BadParameterError`
    naming the first one outside :data:`RANGES` (and how far)."""
    out: dict[str, float] = {}
    for k in MEASUREMENTS:
        if k not in targets or targets[k] is None:
            raise BadParameterError(f"body measurements: {k} is missing (need {', '.join(MEASUREMENTS)} in cm)")
        try:
            v = float(targets[k])
        except (TypeError, ValueError):
            raise BadParameterError(f"body measurements: {k} must be a number of cm, got {targets[k]!r}") from None
        if not np.isfinite(v):
            raise BadParameterError(f"body measurements: {k} must be a finite number of cm, got {v}")
        out[k] = v
    unknown = sorted(set(targets) - set(MEASUREMENTS))
    if unknown:
        raise BadParameterError(f"body measurements: unknown {', '.join(unknown)} (known: {', '.join(MEASUREMENTS)})")
    derived = {"waist - bust": out["waist"] - out["bust"], "hip - bust": out["hip"] - out["bust"]}
    for k, (lo, hi) in RANGES.items():
        v = out[k] if k in out else derived[k]
        if not lo <= v <= hi:
            side = f"{lo - v:.1f} cm under" if v < lo else f"{v - hi:.1f} cm over"
            raise BadParameterError(
                f"body measurements: {k} {v:g} cm is outside what the body model makes "
                f"({lo:g} to {hi:g} cm; {side} its range)"
            )
    return out


def _parameters(x) -> tuple[dict, dict]:
    ph = dict(BASE_PHENOTYPE)
    lc: dict[str, float] = {}
    for (kind, name, *_), v in zip(FREE_PARAMETERS, x):
        (ph if kind == "phenotype" else lc)[name] = float(v)
    return ph, lc


def _start(targets: np.ndarray, starts) -> np.ndarray:
    """The free parameters of the start nearest the targets (cm), or the defaults."""
    x0 = np.array([p[4] for p in FREE_PARAMETERS], dtype=np.float64)
    best = np.inf
    for s in starts or ():
        meas = np.array([s["measurements_cm"][k] for k in MEASUREMENTS], dtype=np.float64)
        d = float(np.abs(meas - targets).sum())
        if d < best:
            ph, lc = s["phenotype"], s["local_changes"]
            vals = [(ph if kind == "phenotype" else lc).get(name, dflt) for kind, name, _, _, dflt in FREE_PARAMETERS]
            best, x0 = d, np.array(vals, dtype=np.float64)
    return x0


class _Evaluator:
    """Body and measurements of a parameter vector (each vector evaluated once)."""

    def __init__(self, model, targets: np.ndarray):
        self.model, self.targets = model, targets
        self.cache: dict = {}

    def __call__(self, x) -> tuple[np.ndarray, Any, Any, dict]:
        key = tuple(np.round(np.asarray(x, dtype=np.float64), 10))
        if key not in self.cache:
            V, rig = self.model.body(*_parameters(x))
            meas = measure_body(V, self.model.faces, what="anny body")
            r = np.array([meas[k] for k in MEASUREMENTS]) - self.targets
            self.cache = {key: (r, V, rig, meas)} if len(self.cache) > 64 else {**self.cache, key: (r, V, rig, meas)}
        return self.cache[key]


def _jacobian(ev: _Evaluator, x: np.ndarray, r: np.ndarray, lo, hi, step: float = 0.02) -> np.ndarray:
    J = np.empty((len(MEASUREMENTS), x.size))
    for i in range(x.size):
        h = step if x[i] + step <= hi[i] else -step
        xi = x.copy()
        xi[i] += h
        J[:, i] = (ev(xi)[0] - r) / h
    return J


def make_body(model, targets: dict, *, starts=None, tol_cm: float = 0.3, max_steps: int = 40) -> dict:
    """Fit Anny's shape to the measurements.

    Parameters
    ----------
    model : AnnyBodyModel
    targets : dict
        ``height``, ``bust``, ``waist``, ``hip`` in cm (:func:`check_measurements`).
    starts : list of dict, optional
        known bodies to start from: ``measurements_cm``, ``phenotype``,
        ``local_changes`` (the body family's facts).
    tol_cm : float
        stop when every measurement is within this many cm of its target.

    Returns
    -------
    dict
        ``V`` (n, 3), ``F`` (m, 3), ``rig``, ``measurements`` (cm),
        ``parameters`` (``phenotype``, ``local_changes``), ``residual_cm``
        (the largest miss), ``evaluations``.

    Raises
    ------
    BadParameterError
        the measurements are outside :data:`RANGES`, or no body of the
        model meets every one within 1 cm (the closest misses named).
    """
    tg = check_measurements(targets)
    t = np.array([tg[k] for k in MEASUREMENTS])
    lo = np.array([p[2] for p in FREE_PARAMETERS])
    hi = np.array([p[3] for p in FREE_PARAMETERS])
    ev = _Evaluator(model, t)
    x0 = _start(t, starts)
    x = x0.copy()
    r = ev(x)[0]
    J = _jacobian(ev, x, r, lo, hi)
    reg = np.full(x.size, _REGULARISATION)
    reg[: _FREE_OF_REGULARISATION + 1] = 0.0
    evaluations = 1 + x.size
    for _ in range(max_steps):
        if np.abs(r).max() <= tol_cm:
            break
        # min |J dx + r|^2 + |reg (x + dx - x0)|^2 within the bounds
        A = np.vstack([J, np.diag(reg)])
        b = np.concatenate([-r, -reg * (x - x0)])
        dx = lsq_linear(A, b, bounds=(lo - x, hi - x)).x
        if np.abs(dx).max() < 1e-6:
            J = _jacobian(ev, x, r, lo, hi)
            evaluations += x.size
            continue
        r_new = ev(x + dx)[0]
        evaluations += 1
        J = J + np.outer(r_new - r - J @ dx, dx) / float(dx @ dx)
        if np.abs(r_new).sum() < np.abs(r).sum():
            x, r = x + dx, r_new
    r, V, rig, meas = ev(x)
    if np.abs(r).max() > 1.0:
        raise BadParameterError(
            "body measurements: the body model cannot make this combination; its closest body misses "
            + ", ".join(f"{k} by {v:+.1f} cm" for k, v in zip(MEASUREMENTS, r) if abs(v) > 1.0)
        )
    return fit_result(model, V, rig, meas, _parameters(x), r, evaluations)
