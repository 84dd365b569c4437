"""Dual Domain Extrapolation (Lévy, SIGGRAPH 2003) on numpy arrays ``(V, F, UV)``.

The algorithm only: no Open3D, no Hydra, no files.  See ``stages/`` for the pipeline.
"""
from .energy import mes_energy, mes_gradient, mes_hessian
from .errors import DDEError
from .metrics import conformal_distortion

__all__ = ["mes_energy", "mes_gradient", "mes_hessian", "conformal_distortion", "DDEError"]
__version__ = "0.1.0"
