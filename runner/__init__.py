"""The GUI-less side of the suite: the ``gst`` Click commands, .mlx filter
scripts, .mlp projects, PLY I/O and batch processing.  Commands hold no
geometry: they read files, call filters of :mod:`gst_filters` and write files.
"""
