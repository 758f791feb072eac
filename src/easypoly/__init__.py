"""easypoly: real-time 3D multi-object tracking of driving scenes (Easy-Poly).

Importing the package loads only numpy-level dependencies; the devkit, numba, Ray and torch
are imported lazily by the modules that need them.
"""

from easypoly.boxes import Boxes
from easypoly.classes import NUSCENES_TRACKING_CLASSES, class_names, register_classes

__version__ = "0.1.0"

__all__ = [
    "Boxes",
    "NUSCENES_TRACKING_CLASSES",
    "__version__",
    "class_names",
    "register_classes",
]
