"""Geometry kernels on plain numpy arrays (numpy, scipy, open3d; no
pymeshlab, no click).  Each module is one algorithm and can be used from a
notebook without a MeshSet.
"""

import os as _os

# The drape's parallel numba loops write disjoint rows (the sums are made
# serially afterwards), so their bytes do not depend on the threading layer
# or the thread count.  OpenMP first: numba otherwise tries TBB first and
# warns on every run where an old TBB is installed (Debian's 2021.5).
if "NUMBA_THREADING_LAYER" not in _os.environ and "NUMBA_THREADING_LAYER_PRIORITY" not in _os.environ:
    import numba as _numba

    _numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]
