"""The analytic synthetic tabletop of the Rust core (for tests and examples).

``Tabletop(channels, seed).render(camera, grid_rows, grid_cols, color)`` gives a
:class:`d3fields.View` with exact depth, labels (box index + 1, 0 = table) and
smooth synthetic descriptors; :func:`corner_cameras` and :func:`w1_cameras`
give the four corner cameras of the reference workloads;
``Tabletop.w1()`` and ``with_motion`` give the W1 scene and moved boxes.
"""

from ._core import Tabletop, corner_cameras, w1_cameras

__all__ = ["Tabletop", "corner_cameras", "w1_cameras"]
