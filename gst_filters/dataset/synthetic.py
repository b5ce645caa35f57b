"""A small synthetic sample: body-like surfaces and draped-looking garments.

Used by the tests and the benchmarks: a dataset made in
seconds, without a cloth simulation.  Everything is a deterministic
function of its parameters and a seed.

Bodies
------
A closed, smooth, star-shaped (per height) surface standing on z = 0,
facing -y, z up, metres.  Each horizontal slice at height z is an ellipse
of half-width ``a(z)`` and half-depth ``b(z)`` (a smooth profile through
feet, hips, waist, bust, shoulders, neck and head) plus a belly bump in
front.  Body shapes scale the profile at the hip, waist and bust and set
the belly (``banana``: bust ~ hip, little waist; ``pear``: wide hips;
``apple``: full waist and belly).  Every body is the same latitude-longitude
grid (``n_around`` x ``n_rings`` vertices plus two poles), so all bodies
share one topology and vertex i is the same place on each.

Garments
--------
An open tube over a height range (a top, a skirt or a dress), on a grid of
``n_around`` x ``n_rows`` vertices in polar coordinates around the body's
axis.  At angle phi and height z its radius is

    rho_g = max(rho_b + ease_min, hang + ease) + folds

with ``rho_b`` the body radius there and ``hang`` the radius cloth would
take hanging from the body above it with inward slope ``k``
(``hang(z) = max over z' >= z of rho_b(z') - k (z' - z)``; loose styles have
a small k), plus an A-line flare below the hip line for skirts and
dresses.  Folds are vertical waves whose amplitude grows with the gap to
the body.  The same style on another body uses that body's ``rho_b``, so a
style's garments share one topology ("drape-looking", not simulated).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import PchipInterpolator

from gst_filters.dataset.write import write_dataset
from gst_filters.errors import BadParameterError

__all__ = [
    "BODY_SHAPES",
    "body_params",
    "random_body_params",
    "body_mesh",
    "GarmentStyle",
    "random_style",
    "garment_mesh",
    "Sample",
    "make_sample",
]

HEIGHT = 1.65
# height (m), half-width (m), depth ratio b / a of the base profile
_Z = np.array([0.0, 0.015, 0.06, 0.25, 0.50, 0.75, 0.92, 1.05, 1.22, 1.36, 1.42, 1.47, 1.53, 1.60, 1.635, 1.65])
_A = np.array([0.0, 0.09, 0.11, 0.12, 0.14, 0.165, 0.175, 0.14, 0.165, 0.185, 0.09, 0.06, 0.075, 0.085, 0.06, 0.0])
_R = np.array([1.0, 0.8, 0.75, 0.8, 0.8, 0.8, 0.8, 0.8, 0.75, 0.65, 0.9, 1.0, 1.1, 1.15, 1.1, 1.0])

BODY_SHAPES = {
    "banana": {"hip": 1.0, "waist": 1.0, "bust": 1.0, "belly": 0.0},
    "pear": {"hip": 1.16, "waist": 1.03, "bust": 0.97, "belly": 0.005},
    "apple": {"hip": 1.04, "waist": 1.2, "bust": 1.06, "belly": 0.04},
}


def body_params(kind: str) -> dict:
    """Shape parameters of a named body type (banana, pear, apple)."""
    if kind not in BODY_SHAPES:
        raise BadParameterError(f"unknown body type '{kind}'; valid: " + ", ".join(BODY_SHAPES))
    return dict(BODY_SHAPES[kind])


def random_body_params(rng) -> dict:
    """A random plausible body (between banana, pear and apple)."""
    return {
        "hip": float(rng.uniform(0.95, 1.2)),
        "waist": float(rng.uniform(0.95, 1.22)),
        "bust": float(rng.uniform(0.95, 1.1)),
        "belly": float(rng.uniform(0.0, 0.04)),
    }


def _bump(z, c, w):
    return np.exp(-0.5 * ((z - c) / w) ** 2)


def _profile(z, p):
    """Half-width a(z) and half-depth b(z) of the body with shape p."""
    a0 = PchipInterpolator(_Z, _A)(z)
    r = PchipInterpolator(_Z, _R)(z)
    s = (
        1.0
        + (p["hip"] - 1.0) * _bump(z, 0.9, 0.09)
        + (p["waist"] - 1.0) * _bump(z, 1.05, 0.06)
        + (p["bust"] - 1.0) * _bump(z, 1.24, 0.06)
    )
    a = a0 * s
    return a, a * r


def body_radius(phi, z, p):
    """Polar radius of the body slice at height z and angle phi (arrays broadcast)."""
    a, b = _profile(z, p)
    rho = a * b / np.sqrt((b * np.cos(phi)) ** 2 + (a * np.sin(phi)) ** 2 + 1e-300)
    front = np.clip(-np.sin(phi), 0.0, None) ** 2  # body faces -y
    return rho + p["belly"] * _bump(z, 1.0, 0.08) * front


def body_mesh(params: dict | str = "banana", *, n_around: int = 48, n_rings: int = 40):
    """A closed body surface.

    Parameters
    ----------
    params : dict or str
        shape parameters (``hip``, ``waist``, ``bust``, ``belly``) or a body
        type name.
    n_around, n_rings : int
        grid resolution; ``2 * n_around * n_rings`` faces.

    Returns
    -------
    V : (n_around * n_rings + 2, 3) float64
    F : (2 * n_around * n_rings, 3) int64, outward oriented
    """
    p = body_params(params) if isinstance(params, str) else params
    # rings denser at the ends, where the profile closes
    s = (np.arange(n_rings) + 0.5) / n_rings
    z = HEIGHT * (0.5 - 0.5 * np.cos(np.pi * s))
    phi = 2 * np.pi * np.arange(n_around) / n_around
    Z, PHI = np.meshgrid(z, phi, indexing="ij")  # (rings, around)
    rho = body_radius(PHI, Z, p)
    ring = np.stack([rho * np.cos(PHI), rho * np.sin(PHI), Z], axis=-1).reshape(-1, 3)
    V = np.concatenate([[[0.0, 0.0, 0.0]], ring, [[0.0, 0.0, HEIGHT]]])
    idx = 1 + np.arange(n_rings * n_around).reshape(n_rings, n_around)
    nxt = np.roll(idx, -1, axis=1)
    a, b = idx[:-1], nxt[:-1]
    c, d = nxt[1:], idx[1:]
    quads = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    top = V.shape[0] - 1
    bottom_cap = np.stack([np.zeros(n_around, int), nxt[0], idx[0]], 1)
    top_cap = np.stack([np.full(n_around, top), idx[-1], nxt[-1]], 1)
    F = np.concatenate([bottom_cap, quads, top_cap]).astype(np.int64)
    return V, F


@dataclass
class GarmentStyle:
    """Parameters of one synthetic garment style (lengths in metres)."""

    name: str
    z_lo: float
    z_hi: float
    ease: float
    slope: float
    folds: int
    fold_amp: float
    phase: float
    twist: float
    flare: float = 0.0
    ease_min: float = 0.006

    def to_json(self) -> dict:
        return {k: (float(v) if isinstance(v, (float, np.floating)) else v) for k, v in self.__dict__.items()}


def random_style(rng, name: str) -> GarmentStyle:
    """A random top, skirt or dress."""
    kind = rng.integers(3)
    if kind == 0:  # top
        z_lo, z_hi = rng.uniform(0.85, 1.0), rng.uniform(1.32, 1.38)
    elif kind == 1:  # skirt
        z_lo, z_hi = rng.uniform(0.45, 0.75), rng.uniform(1.0, 1.07)
    else:  # dress
        z_lo, z_hi = rng.uniform(0.45, 0.8), rng.uniform(1.32, 1.38)
    return GarmentStyle(
        name=name,
        z_lo=float(z_lo),
        z_hi=float(z_hi),
        ease=float(rng.uniform(0.004, 0.03)),
        slope=float(rng.uniform(0.15, 1.5)),
        folds=int(rng.integers(5, 13)),
        fold_amp=float(rng.uniform(0.1, 0.45)),
        phase=float(rng.uniform(0, 2 * np.pi)),
        twist=float(rng.uniform(-2, 2)),
        flare=float(rng.uniform(0.0, 0.25)) if kind else 0.0,
    )


def garment_mesh(style: GarmentStyle, body: dict | str = "banana", *, n_around: int = 64, n_rows: int = 40):
    """The garment ``style`` on body ``body`` (see the module notes).

    Returns
    -------
    V : (n_around * n_rows, 3) float64
    F : (2 * n_around * (n_rows - 1), 3) int64, outward oriented
    """
    p = body_params(body) if isinstance(body, str) else body
    z = np.linspace(style.z_lo, style.z_hi, n_rows)
    phi = 2 * np.pi * np.arange(n_around) / n_around
    Z, PHI = np.meshgrid(z, phi, indexing="ij")
    rho_b = body_radius(PHI, Z, p)
    k = style.slope
    h = rho_b - k * Z
    M = np.maximum.accumulate(h[::-1], axis=0)[::-1]
    hang = M + k * Z
    # A-line flare below the hip line
    hang = hang + style.flare * np.clip(0.9 - Z, 0.0, None)
    rho = np.maximum(rho_b + style.ease_min, hang + style.ease)
    gap = rho - rho_b
    wave = 0.5 + 0.5 * np.sin(style.folds * PHI + style.phase + style.twist * (Z - style.z_lo))
    # folds fade in below the top edge (where the garment is held)
    fade = np.clip((style.z_hi - Z) / 0.12, 0.0, 1.0)
    rho = rho + style.fold_amp * gap * wave * fade
    V = np.stack([rho * np.cos(PHI), rho * np.sin(PHI), Z], axis=-1).reshape(-1, 3)
    idx = np.arange(n_rows * n_around).reshape(n_rows, n_around)
    nxt = np.roll(idx, -1, axis=1)
    a, b, c, d = idx[:-1], nxt[:-1], nxt[1:], idx[1:]
    F = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)]).astype(
        np.int64
    )
    return V, F


@dataclass
class Sample:
    """A synthetic dataset in memory.

    Attributes
    ----------
    standard_body : str
    bodies : dict name -> (V, F)
    body_params : dict name -> shape parameters
    styles : dict style -> dict body -> (V, F)
    style_params : dict style -> GarmentStyle
    """

    standard_body: str
    bodies: dict = field(default_factory=dict)
    body_params: dict = field(default_factory=dict)
    styles: dict = field(default_factory=dict)
    style_params: dict = field(default_factory=dict)

    def write(self, root) -> None:
        """Write the sample as a dataset folder (``docs/dataset.md``)."""
        write_dataset(
            root,
            standard_body=self.standard_body,
            bodies=self.bodies,
            styles=self.styles,
            body_info={
                b: {"type": b if b in BODY_SHAPES else "synthetic", "params": self.body_params[b]} for b in self.bodies
            },
            style_info={s: {"type": "synthetic", "params": st.to_json()} for s, st in self.style_params.items()},
        )


def make_sample(
    seed: int = 0,
    *,
    n_styles: int = 8,
    targets=("pear", "apple"),
    body_res: tuple[int, int] = (48, 40),
    garment_res: tuple[int, int] = (64, 40),
    extra_bodies: int = 0,
) -> Sample:
    """A deterministic synthetic sample: the banana standard body, the named
    target bodies (plus ``extra_bodies`` random ones, ``body_00``...), and
    ``n_styles`` random styles (``style_00``...) draped on every body.

    Parameters
    ----------
    body_res : (n_around, n_rings)
    garment_res : (n_around, n_rows)
    """
    rng = np.random.default_rng(seed)
    smp = Sample(standard_body="banana")
    names = ["banana", *targets]
    params = {b: body_params(b) for b in names}
    for i in range(extra_bodies):
        params[f"body_{i:02d}"] = random_body_params(rng)
    for b, p in params.items():
        smp.bodies[b] = body_mesh(p, n_around=body_res[0], n_rings=body_res[1])
        smp.body_params[b] = p
    for i in range(n_styles):
        st = random_style(rng, f"style_{i:02d}")
        smp.style_params[st.name] = st
        smp.styles[st.name] = {
            b: garment_mesh(st, p, n_around=garment_res[0], n_rows=garment_res[1]) for b, p in params.items()
        }
    return smp
