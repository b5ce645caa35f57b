"""The GUI-less side of the suite: the ``gst`` Click commands
(:mod:`runner.commands`), .mlx filter scripts (:mod:`runner.mlx`, with the
built-in table of :mod:`runner.builtins`), .mlp projects (:mod:`runner.mlp`),
script replay (:mod:`runner.engine`) and batch processing
(:mod:`runner.batch`).  Commands hold no geometry: they read files, call
:mod:`gst_filters` and write files.
"""
