"""The cloth drape: a placed sewing pattern sewn, welded and settled on a body.

:func:`~gst_filters.drape.solver.drape` with
:class:`~gst_filters.drape.params.DrapeParams`; the projective-dynamics
substep (:mod:`.system`), contact (:mod:`.contact`), strain and bending
terms (:mod:`.pd_terms`), the untangle, the quality gates and the placed
pattern it consumes (:mod:`.placed`).  Plain arrays in and out (numpy,
scipy, open3d, numba; no pymeshlab, no click, no file I/O).
"""
