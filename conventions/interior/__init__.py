"""The interior-model registry (see :mod:`conventions.interior.base` for the contract).

``conventions.interior.names()`` lists the models; ``get(name)`` returns one. Registered here:
``pinhole``, ``opencv`` (k1, k2, p1, p2, k3), ``brown-forward`` and ``brown-correction``.
:class:`~conventions.camera.Interior` picks its model from its distortion object.
"""

from .base import (
    INVERSION_MAX_ITER, INVERSION_TOL_MM, InteriorModel, NotRepresentableError, get, names, newton_invert, register,
)
from .pinhole import PINHOLE
from .opencv import OPENCV, OpenCVDistortion
from .brown import BROWN_CORRECTION, BROWN_FORWARD, BrownDistortion

__all__ = [
    "InteriorModel", "register", "get", "names", "NotRepresentableError", "INVERSION_TOL_MM", "INVERSION_MAX_ITER",
    "newton_invert", "PINHOLE", "OPENCV", "BROWN_FORWARD", "BROWN_CORRECTION", "OpenCVDistortion", "BrownDistortion",
    "model_of",
]


def model_of(distortion) -> InteriorModel:
    """The interior model of an ``Interior.distortion`` value (None -> pinhole)."""
    if distortion is None:
        return PINHOLE
    name = getattr(distortion, "model_name", None)
    if not isinstance(name, str):
        raise TypeError(
            f"distortion must be a conventions distortion model (OpenCVDistortion, BrownDistortion) or None, "
            f"got {distortion!r} ({type(distortion).__name__})"
        )
    return get(name)
