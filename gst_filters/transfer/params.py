"""The transfer's settings: one parameter object, :class:`TransferParams`.

Its public settings (those with an ``mlx`` name) are the parameters of the
Apply Garment Style Transfer filter and the options of ``gst transfer``;
the others are research settings, measured by ``gst evaluate``'s variant
grid and reachable from Python.  docs/decisions.md lists the measurements
behind each default.
"""

from __future__ import annotations

from dataclasses import dataclass

from gst_filters.errors import BadParameterError
from gst_filters.geometry.correspondence import VARIANTS
from gst_filters.settings import Settings, setting

__all__ = ["MODES", "DEFAULT_MODE", "PAPER_MODE", "MODEL_MODES", "TransferParams"]

#: what a transfer applies to a new garment
MODES = ("mean", "predicted", "body", "identity", "field")
#: the mode the evaluation measures best, the default everywhere
DEFAULT_MODE = "field"
#: the seed paper's method (PCA model, beta = 0)
PAPER_MODE = "mean"
#: the modes that need a deformation model
MODEL_MODES = ("field", "mean", "predicted")


@dataclass(frozen=True)
class TransferParams(Settings):
    """Settings of one transfer (:meth:`~gst_filters.transfer.garment.GarmentTransfer.to_body`).

    Lengths in metres.  The ``field_*`` settings apply to mode ``field``
    only (docs/method.md, "Mode field").
    """

    STAGE = "transfer"

    mode: str = setting(
        DEFAULT_MODE,
        "What is applied to the garment: 'field' (the learned displacement field of the training drapes; "
        "the default), 'mean' (the paper's method: the model's mean per-triangle deformation), "
        "'predicted' (mean + components, coefficients predicted from the garment's looseness), "
        "'body' (the body's own per-triangle transform; no model), 'identity' (a solver check)",
        mlx="Mode",
        choices=MODES,
    )
    resolve_collisions: bool = setting(True, "Push the result out of the target body", mlx="ResolveCollisions")
    clearance: float = setting(
        0.003,
        "Gap (metres) kept between the garment and the target body",
        mlx="Clearance",
        ge=0.0,
        le=0.05,
        length="target_body",
    )
    field_anchor_length: float = setting(
        0.01,
        "Mode field: length (metres) above which a tight garment follows the learned displacement "
        "field; shorter detail, its own folds, is kept",
        mlx="FieldAnchorLength",
        ge=1e-3,
        le=1.0,
    )
    field_anchor_loose: float = setting(
        0.0,
        "Mode field: the same length for a loose garment (median offset from the skin 3 cm or more, "
        "linear from 1 cm); 0: the length the model's tuning table gives for this garment, 2.5 cm "
        "where the model has none",
        mlx="FieldAnchorLengthLoose",
        ge=0.0,
        le=1.0,
    )

    # -- research settings (Python API and the evaluation's grid) ----------
    anchor_length: float = setting(
        0.3, "Modes other than field: length above which the body displacement corrects drift", gt=0.0, le=1e3
    )
    field_anchor_offsets: tuple = setting(
        (0.01, 0.03),
        "Mode field: the median offsets from the skin of a tight and of a loose garment "
        "(the anchor length goes linearly between)",
        ge=0.0,
    )
    field_sigma: float = setting(0.03, "Mode field: Gaussian width of the field's kernel in space", gt=0.0)
    field_neighbours: int = setting(
        64, "Mode field: the nearest training samples each point's field is fitted from", ge=1, le=4096
    )
    field_offset_scale: float = setting(
        0.01, "Mode field: Gaussian width of the kernel in the cloth's offset from the skin (0: space alone)", ge=0.0
    )
    field_slope_ridge: float = setting(
        0.03,
        "Mode field: ridge on the slopes of the local-linear fit, in units of the kernel width (0: the kernel mean)",
        ge=0.0,
    )
    field_style_scale: float = setting(
        0.04, "Mode field: scale of the training styles' likeness to the garment (0: every style alike)", ge=0.0
    )
    field_style_radius: float = setting(
        0.3, "Mode field: radius over the garment of that likeness (0: one likeness per style)", ge=0.0
    )
    field_looseness_scale: float = setting(
        0.5, "Mode field: scale of the styles' likeness to the garment in looseness (0: off)", ge=0.0
    )
    field_cell: float = setting(
        0.015,
        "Mode field: the field fitted at one point per cube of this side in its metric (place, and the offset "
        "scaled), the other vertices taking the nearest such fit extended by its slopes (0: fitted at every vertex)",
        ge=0.0,
    )
    field_likeness_cell: float = setting(
        0.03, "Mode field: the cell of the garment points at which the likeness is measured", gt=0.0
    )
    field_mirror: bool = setting(
        True, "Mode field: add the training cloth's mirror images where both bodies are mirror-symmetric"
    )
    field_mirror_tolerance: float = setting(
        0.001,
        "Mode field: a body is mirror-symmetric where its mirrored vertices lie on average within this of its surface",
        gt=0.0,
    )
    field_tune: bool = setting(
        True, "Mode field: with FieldAnchorLengthLoose 0, use the model's tuning table where it has one"
    )
    field_tune_styles: int = setting(
        3, "Mode field: the likest training styles whose tuning rows choose the anchor length", ge=1
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        o = self.field_anchor_offsets
        if len(o) != 2 or not o[0] < o[1]:
            raise BadParameterError(
                f"{self.STAGE} setting 'field_anchor_offsets' must be two offsets, the tight one below the loose one, "
                f"got {o!r}"
            )

    @property
    def needs_model(self) -> bool:
        """Whether the mode applies a deformation model."""
        return self.mode in MODEL_MODES


@dataclass(frozen=True)
class LearnParams(Settings):
    """Settings of learning a deformation model (:func:`~gst_filters.transfer.learn.fit_model`
    and the tuning table of :mod:`gst_filters.transfer.tuning_measure`)."""

    STAGE = "learn"

    components: int = setting(
        0,
        "Principal components to keep; 0: the fewest that reach the explained-variance fraction",
        mlx="Components",
        ge=0,
    )
    variance: float = setting(
        0.95,
        "With 0 components: the explained-variance fraction the kept components reach",
        mlx="ExplainedVariance",
        gt=0.0,
        le=1.0,
    )
    min_count: int = setting(
        1, "Body triangles valid in fewer styles take the body's own transform", mlx="MinCount", ge=1
    )
    max_distance: float = setting(
        0.08,
        "Coverage threshold (metres) of the garment-body correspondence",
        mlx="MaxDistance",
        gt=0.0,
        length="standard_body",
    )
    variant: str = setting(
        "pass1",
        "Per body triangle: the transform of its nearest garment triangle (pass1, the paper) or the "
        "mean of the garment triangles mapped to it (averaged)",
        mlx="Variant",
        choices=VARIANTS,
    )
    tune_field_anchor: bool = setting(
        True,
        "Measure mode field's tuning table: each training style transferred by the model of the others "
        "with each loose anchor length (2.5, 2, 3 cm), so that a transfer takes the best for the garment's "
        "likest styles (about 2 s a style)",
        mlx="TuneFieldAnchor",
    )
    tune_tight_anchor: bool = setting(
        False, "With the tuning table: the tight anchor length 1.5 cm tried beside 1 cm too (twice the time)"
    )

    def fit_kwargs(self) -> dict:
        """The keyword arguments of :func:`~gst_filters.transfer.learn.fit_model`."""
        if self.components:
            return {"components": self.components, "min_count": self.min_count}
        return {"variance": self.variance, "min_count": self.min_count}
