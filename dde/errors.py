"""Typed errors of the DDE stage.

Every error a user can meet derives from :class:`DDEError`.  The CLI prints
``dde-pipeline: error: <file>: <message>`` on one line and exits with status 2;
``debug=true`` shows the traceback as well.

The classes carry an optional ``path`` so that the message names the file
that caused the problem (the input mesh, a config file, ...).
"""
from __future__ import annotations


class DDEError(Exception):
    """Base class of every error raised on purpose by this package."""

    exit_code = 2

    def __init__(self, message: str, path: str | None = None):
        super().__init__(message)
        self.message = message
        self.path = path

    def __str__(self) -> str:  # one line, file first
        return f"{self.path}: {self.message}" if self.path else self.message


class InputError(DDEError):
    """The input file cannot be used: missing, unreadable or of the wrong kind."""


class MeshFileNotFoundError(InputError):
    """The input path does not exist or is not a file."""


class UnsupportedFormatError(InputError):
    """The file extension is not one the loader reads."""


class EmptyMeshError(InputError):
    """The file holds no vertices, or no faces."""


class InvalidMeshError(InputError):
    """The arrays are not a valid triangle mesh (NaN/Inf coordinates, bad indices, ...)."""


class ConfigError(DDEError):
    """A configuration value is missing or out of range."""


class TopologyError(DDEError):
    """The mesh or a chart has a topology the algorithm cannot handle
    (non-manifold edges left, a chart that is not a disc with holes, ...)."""


class ParameterizationError(DDEError):
    """LSCM returned non-finite coordinates or flipped triangles (see libigl issue 2439)."""


class TriangulationError(DDEError):
    """The constrained Delaunay triangulation of a hole in parameter space failed
    (self-intersecting outline, Steiner points on the boundary, ...)."""


class OptimizationError(DDEError):
    """The MES minimization produced non-finite positions or a singular system."""


class ResourceError(DDEError):
    """A resource guard refused the work: the memory estimate of a sparse factorization
    above ``optimize.max_memory_gb``, ... (see the README's robustness section)."""


class OutputError(DDEError):
    """The output could not be written."""
