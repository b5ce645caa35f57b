"""The colour map used to show vertex quality.

MeshLab's "Colorize by vertex Quality" ramp, reproduced so a field is visible
in any MeshLab version: red at the low end, through yellow, green and cyan,
to blue at the high end (hue 0 -> 240 degrees, full saturation and value).
The range is ``[lo, hi]``, by default the min and max of the finite values;
values outside it take the end colours, NaN is grey.
"""

from __future__ import annotations

import numpy as np

__all__ = ["quality_to_rgba"]


def quality_to_rgba(q, value_range: tuple[float, float] | None = None) -> np.ndarray:
    """RGBA colours in [0, 1] for qualities ``q``.

    Parameters
    ----------
    q : (n,) float
    value_range : (lo, hi), optional

    Returns
    -------
    C : (n, 4) float64
    """
    q = np.asarray(q, dtype=np.float64).reshape(-1)
    finite = np.isfinite(q)
    if value_range is None:
        if finite.any():
            lo, hi = float(q[finite].min()), float(q[finite].max())
        else:
            lo, hi = 0.0, 1.0
    else:
        lo, hi = map(float, value_range)
    span = hi - lo
    t = np.zeros_like(q) if span <= 0 else np.clip((np.where(finite, q, lo) - lo) / span, 0.0, 1.0)
    h = t * 4.0  # 0 red, 1 yellow, 2 green, 3 cyan, 4 blue
    r = np.clip(2.0 - h, 0.0, 1.0)
    g = np.where(h < 3.0, np.clip(h, 0.0, 1.0), np.clip(4.0 - h, 0.0, 1.0))
    b = np.clip(h - 2.0, 0.0, 1.0)
    C = np.stack([r, g, b, np.ones_like(t)], axis=1)
    C[~finite, :3] = 0.5
    return C
