"""The drape's settings (:class:`DrapeParams`) and its result (:class:`DrapeResult`).

The public settings (those with an ``mlx`` name) are the drape parameters
of the Cloth Drape filter and the options of ``gst drape``; the others are
research settings, reachable from Python, ``gst drape --set NAME=VALUE``
and ``gst dataset build --drape-for STYLE:NAME=VALUE``.  docs/drape.md
gives the reasons and the measurements behind each default.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gst_filters.errors import BadParameterError
from gst_filters.settings import Settings, setting

__all__ = ["DrapeParams", "DrapeResult"]


@dataclass(frozen=True)
class DrapeParams(Settings):
    """Settings of :func:`~gst_filters.drape.solver.drape` (SI units).

    Attributes
    ----------
    thickness : cloth-cloth contact distance (m), twice a vertex's largest move in a substep.
    thickness_per_edge : the contact distance used is at most this times the median rest edge (0: off).
    clearance : distance kept between the cloth and the skin (m).
    density : areal density of the cloth (kg/m^2).
    stretch_stiffness : weight of the in-plane strain (stretch and shear) term (N/m).
    bend_stiffness : bending stiffness (N m).
    seam_stiffness : weight of a seam spring (N/m per pair).
    friction : Coulomb friction against the body, settle phase.
    sew_friction : Coulomb friction against the body while sewing.
    contact_weight : weight of the proximal body-contact term, relative to M/dt^2.
    gravity : gravity (m/s^2, along -z).
    dt : substep (s).
    iterations : local/global iterations per substep.
    strain_limit : largest stretch a triangle keeps after a settle substep (0: off, else >= 1).
    strain_limit_passes : Gauss-Seidel passes of the strain limit on a garment of strain_limit_vertices.
    strain_limit_vertices : a finer garment gets passes growing with sqrt(n / this) (0: off).
    strain_limit_order : the limit's sweep order, 'height' (top down) or 'mesh'.
    strain_limit_rounds : alternations of the limit and the body push after the push.
    damping : velocity decay rate (1/s).
    sew_speed : rate at which every seam's allowed gap shrinks (m/s).
    seam_tolerance : seams count as closed below this gap (m).
    settle_speed : the stopping rule's speed limit (m/s).
    settle_window : substeps over which the stopping rule averages the speed (1: instantaneous).
    settle_steps : consecutive substeps the averaged speed stays under the limit.
    min_settle_steps : settle substeps before the rule is tested.
    max_sew_steps : step cap of the sew phase (a failure).
    max_settle_steps : step cap of the settle phase (a failure unless the long-window test holds).
    settle_long_window : substeps of the test at the settle cap (0: no such test).
    settle_excursion : widest swing (m) the test at the cap allows.
    self_collision : cloth-cloth contact on (off only for experiments).
    self_collision_passes : Jacobi passes of the cloth-cloth correction per substep.
    edge_contact : body contact at edge midpoints too, while sewing.
    self_contact_ring1 : cloth-cloth contact skips only the triangles a vertex is a corner of.
    self_contact_near : distance kept from the triangles one ring away, fraction of the thickness.
    contact_inelastic : the cloth-cloth push may stop a vertex, not throw it.
    cloth_friction : Coulomb friction of cloth on cloth.
    self_contact_edges : cloth-cloth contact between edge pairs too, where the cloth is coarse.
    untangle : most untangle events of the settle phase (0: none).
    untangle_rounds : smoothing rounds of one untangle event.
    untangle_iterations : umbrella smoothing iterations of one round.
    untangle_after : untangle a drape still moving at every multiple of this many settle steps (0: off).
    coarse_start : drape the pattern's coarser triangulation first and start from it.
    sdf_spacing : grid spacing of the body's signed distance (m).
    perturbation : std. deviation (m) of a random displacement of the start (0: none).
    seed : seed of that displacement.

    Notes
    -----
    Every range is checked at construction; ``strain_limit`` is 0 (off) or
    at least 1.  docs/drape.md ("Parameters") gives each setting's reason.
    """

    STAGE = "drape"

    thickness: float = setting(
        0.004, "Cloth-cloth contact distance (m); a vertex moves at most half of it per substep", gt=0
    )
    thickness_per_edge: float = setting(
        0.42,
        "The contact distance used is at most this fraction of the garment's median rest edge "
        "(0: the thickness on any mesh)",
        ge=0,
    )
    clearance: float = setting(0.003, "Distance kept between the cloth and the skin (m)", gt=0)
    density: float = setting(0.15, "Areal density of the cloth (kg/m^2)", gt=0)
    stretch_stiffness: float = setting(2000.0, "Weight of the in-plane strain (stretch and shear) term (N/m)", gt=0)
    bend_stiffness: float = setting(2e-6, "Bending stiffness (N m)", ge=0)
    seam_stiffness: float = setting(2e4, "Weight of a seam spring (N/m per pair)", gt=0)
    friction: float = setting(0.3, "Coulomb friction coefficient against the body (settle phase)", ge=0)
    sew_friction: float = setting(0.0, "Coulomb friction coefficient against the body while sewing", ge=0)
    contact_weight: float = setting(
        100.0, "Weight of the proximal body-contact term in the solve, relative to mass/dt^2", ge=0
    )
    gravity: float = setting(9.81, "Gravity (m/s^2, along -z)", gt=0)
    dt: float = setting(0.005, "Substep (s)", gt=0)
    iterations: int = setting(6, "Local/global iterations per substep", ge=1)
    strain_limit: float = setting(
        1.05, "Largest stretch a triangle keeps after each settle substep (0: off, else >= 1)", ge=0
    )
    strain_limit_passes: int = setting(
        10,
        "Gauss-Seidel passes of the strain limit each time it is applied, on a garment of "
        "strain_limit_vertices or fewer",
        ge=1,
    )
    strain_limit_vertices: int = setting(
        1500,
        "A garment of n welded vertices, more than this, gets ceil(passes x sqrt(n / this)) "
        "strain-limit passes (0: the same passes on any mesh)",
        ge=0,
    )
    strain_limit_order: str = setting(
        "height",
        "Order of the strain limit's sweep: 'height' from the highest triangle at the weld "
        "down, 'mesh' the triangle order",
        choices=("mesh", "height"),
    )
    strain_limit_rounds: int = setting(3, "Alternations of the strain limit and the body push after the push", ge=1)
    damping: float = setting(4.0, "Velocity decay rate (1/s): v *= exp(-damping dt) each substep", ge=0)
    sew_speed: float = setting(0.3, "Rate at which every seam's allowed gap shrinks (m/s)", gt=0)
    seam_tolerance: float = setting(1e-3, "Seams count as closed below this gap (m)", gt=0)
    settle_speed: float = setting(1e-3, "Stopping rule: the speed limit (m/s)", gt=0)
    settle_window: int = setting(
        20,
        "Stopping rule: the substeps over which the largest vertex speed is averaged (1: the instantaneous speed)",
        ge=1,
    )
    settle_steps: int = setting(
        10, "Stopping rule: the consecutive substeps the averaged speed stays under the limit", ge=1
    )
    min_settle_steps: int = setting(40, "Settle substeps before the stopping rule is tested", ge=0)
    max_sew_steps: int = setting(2000, "Step cap of the sew phase (reaching it is a failure)", ge=1)
    max_settle_steps: int = setting(
        3000, "Step cap of the settle phase (reaching it is a failure unless the long-window test holds there)", ge=1
    )
    settle_long_window: int = setting(
        300,
        "At the settle cap the drape has still settled if, over this many last substeps, every "
        "vertex netted under the speed limit and none swung farther than settle_excursion "
        "(0: no such test)",
        ge=0,
    )
    settle_excursion: float = setting(2e-3, "The widest swing (m) the test at the settle cap allows", gt=0)
    self_collision: bool = setting(True, "Cloth-cloth contact (off only for experiments)")
    self_collision_passes: int = setting(2, "Jacobi passes of the cloth-cloth correction per substep", ge=1)
    edge_contact: bool = setting(
        True, "Body contact at the midpoint of every cloth edge too (half the clearance), while sewing"
    )
    self_contact_ring1: bool = setting(
        True,
        "Cloth-cloth contact skips only the triangles a vertex is a corner of (off: every "
        "triangle within one ring of it)",
    )
    self_contact_near: float = setting(
        0.25,
        "Distance a vertex of fine cloth keeps from the triangles one ring away, as a fraction "
        "of the thickness (0: not tested)",
        ge=0,
        le=1,
    )
    contact_inelastic: bool = setting(True, "The cloth-cloth push of a substep may stop a vertex, not throw it")
    cloth_friction: float = setting(0.0, "Coulomb friction coefficient of cloth on cloth (self-contact)", ge=0)
    self_contact_edges: bool = setting(
        True, "Cloth-cloth contact between pairs of edges too, where the cloth is coarse against the thickness"
    )
    untangle: int = setting(
        3,
        "Most untangle events of the settle phase: faces that cross another face are smoothed "
        "apart and the drape settles again (0: off)",
        ge=0,
    )
    untangle_rounds: int = setting(4, "Smoothing rounds of one untangle event, one ring wider each", ge=1)
    untangle_iterations: int = setting(4, "Umbrella smoothing iterations of one untangle round", ge=1)
    untangle_after: int = setting(
        1500,
        "Also untangle a drape still moving at every multiple of this many settle steps "
        "(0: only when the stopping rule is met)",
        ge=0,
    )
    coarse_start: bool = setting(
        True,
        "A pattern that carries a coarser triangulation of itself is draped at that level first "
        "and the garment starts from it",
    )
    sdf_spacing: float = setting(0.005, "Grid spacing of the body's signed distance (m)", gt=0)
    perturbation: float = setting(
        0.0,
        "Std. deviation (m) of a random displacement of the start, for a re-drape (0: none)",
        mlx="Perturbation",
        ge=0,
    )
    seed: int = setting(0, "Seed of the start perturbation", mlx="Seed", ge=0)

    def __post_init__(self) -> None:
        super().__post_init__()
        if 0 < self.strain_limit < 1.0:
            raise BadParameterError(
                f"{self.STAGE} setting 'strain_limit' must be 0 (off) or >= 1, got {self.strain_limit!r}"
            )


@dataclass
class DrapeResult:
    """The welded, draped garment and its statistics.

    Attributes
    ----------
    V : (n, 3) float64
        draped vertex positions (welded numbering of
        :func:`~gst_filters.drape.placed.weld_map`).
    F : (m, 3) int64
        triangles (the pattern's faces in the welded numbering).
    vertex_stretch : (n,) float64
        largest stretch ratio of the triangles around each vertex.
    face_stretch, face_compression : (m,) float64
        singular values of each triangle's deformation (rest_uv -> 3D).
    stats : dict
        gate figures, step counts, stage times (JSON-able).
    status : str
        ``"ok"`` or ``"failed"``.
    failures : list of str
    energy : (k,) float64
        total energy after each substep of the settle phase.
    """

    V: np.ndarray
    F: np.ndarray
    vertex_stretch: np.ndarray
    face_stretch: np.ndarray
    face_compression: np.ndarray
    stats: dict
    status: str
    failures: list = field(default_factory=list)
    energy: np.ndarray = field(default_factory=lambda: np.zeros(0))
