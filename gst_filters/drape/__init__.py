"""The cloth drape: a placed sewing pattern sewn, welded and settled on a body.

:func:`~gst_filters.drape.solver.drape` with
:class:`~gst_filters.drape.params.DrapeParams`; the projective-dynamics
substep (:mod:`.system`), contact (:mod:`.contact`), strain and bending
terms (:mod:`.pd_terms`), the untangle, the quality gates and the placed
pattern it consumes (:mod:`.placed`).  Plain arrays in and out (numpy,
scipy, open3d, numba; no pymeshlab, no click, no file I/O).
"""

import os as _os

# The drape's parallel numba loops write disjoint rows (the sums are made
# serially afterwards), so their bytes do not depend on the threading layer
# or the thread count.  OpenMP first: numba otherwise tries TBB first and
# warns on every run where an old TBB is installed (Debian's 2021.5).
if "NUMBA_THREADING_LAYER" not in _os.environ and "NUMBA_THREADING_LAYER_PRIORITY" not in _os.environ:
    import numba as _numba

    _numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]  # type: ignore[attr-defined]
