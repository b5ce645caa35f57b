"""Geometry kernels on plain numpy arrays (numpy, scipy, open3d; no
pymeshlab, no click).  Each module is one algorithm and can be used from a
notebook without a MeshSet.
"""
