"""D³Fields: a fused 3D descriptor field from several RGB-D views.

numpy in, numpy out. The heavy work runs in Rust with the GIL released.

* :class:`Camera` — pinhole intrinsics + (4, 4) world→camera pose.
* :class:`View` — depth (H, W), features (h, w, C), masks (H, W) labels or
  (h, w, M) probabilities, optional colour (H, W, 3).
* :class:`Field` — ``geometry``, ``query``, ``backward``, ``reference``,
  ``grid`` over a list of views.
* :class:`Grid` — a regular grid of query points.
* :mod:`d3fields.features` — foundation-model feature extractors (DINOv2 via
  torch, if installed).
* :mod:`d3fields.synthetic` — an analytic tabletop scene.

Units: metres, pixels; images are row-major (H, W[, C]).
"""

from ._core import MAX_VIEWS, Camera, Field, Grid, View, __version__
from . import features, synthetic

__all__ = ["MAX_VIEWS", "Camera", "View", "Field", "Grid", "features", "synthetic", "__version__"]
