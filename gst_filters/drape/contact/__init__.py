"""Contact for the cloth drape, outside the solve's matrix.

* :mod:`.body_sdf` - the body's signed distance on a grid (:class:`BodySDF`);
* :mod:`.body_push` - vertices and edge midpoints pushed out of the body
  (:func:`project_body`, :func:`project_edges`, :class:`BodyDistances`);
* :mod:`.vertex_triangle` - cloth-cloth vertex-triangle proximity
  (:func:`self_contact`, :func:`ring_csr`);
* :mod:`.edge_edge` - cloth-cloth edge-edge proximity (the second pass of
  :func:`self_contact`);
* :mod:`.candidates` - the candidate pairs kept between passes
  (:class:`ContactCandidates`);
* :mod:`.shared` - the numba helpers the two cloth-cloth tests share.

Plain arrays in and out; the numba loops that run in parallel write
disjoint rows and every sum is made serially in a fixed order, so the
results do not depend on the threads.
"""

from gst_filters.drape.contact.body_push import BodyDistances, project_body, project_edges
from gst_filters.drape.contact.body_sdf import BodySDF
from gst_filters.drape.contact.candidates import ContactCandidates
from gst_filters.drape.contact.vertex_triangle import ring_csr, self_contact

__all__ = ["BodySDF", "BodyDistances", "ContactCandidates", "project_body", "project_edges", "ring_csr", "self_contact"]
