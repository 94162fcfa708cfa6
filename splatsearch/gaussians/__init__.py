"""3D Gaussian Splatting for the Map Generation Module (paper section IV.A.1, Eq. 2-5).

- :class:`Gaussians`: the parameters (means, wxyz quaternions, log-scales, logit-opacities, colours).
- :class:`Rasterizer` and :func:`default_rasterizer` (CPU numba / CUDA gsplat): differentiable RGB,
  expected depth and opacity for C cameras.
- :class:`OnlineGaussianMap` and :class:`MapConfig`: the online sparse map of ActiveSplat (Eq. 3-5).
"""

from .online_map import MapConfig, MapRender, OnlineGaussianMap, UpdateStats
from .params import Gaussians
from .rasterizer import CPURasterizer, CUDARasterizer, Rasterizer, default_rasterizer

__all__ = ["Gaussians", "Rasterizer", "CPURasterizer", "CUDARasterizer", "default_rasterizer",
           "MapConfig", "MapRender", "OnlineGaussianMap", "UpdateStats"]
