"""SplatSearch: Instance Image Goal Navigation with an online 3DGS map and multi-view diffusion inpainting.

Subpackages follow the paper's modules: MGM (``gaussians``, ``mapping``), SOIM (``soim``),
NVSM (``nvsm``), VCICN (``vcicn``), FEM (``fem``), EP (``planner``), composed by ``agent``.
"""

__version__ = "0.1.0"
