"""Dataset folders (layout and rules: ``docs/dataset.md``).

* :mod:`~gst_filters.dataset.read`: :func:`read_dataset` checks a folder
  and loads its meshes; :mod:`~gst_filters.dataset.write` writes one from
  meshes in memory;
* :mod:`~gst_filters.dataset.build`: ``gst dataset build``, every style
  draped on every body, from the inputs of
  :mod:`~gst_filters.dataset.sources`, through the job list of
  :mod:`~gst_filters.dataset.jobs`, the reuse of an earlier build's drapes
  (:mod:`~gst_filters.dataset.reuse`) and the manifest of
  :mod:`~gst_filters.dataset.records`;
* :mod:`~gst_filters.dataset.drape_job`: one drape from files to files
  (``gst drape``);
* :mod:`~gst_filters.dataset.training`: a folder's training pairs;
* :mod:`~gst_filters.dataset.synthetic`: a synthetic dataset made without
  a cloth simulation.
"""
