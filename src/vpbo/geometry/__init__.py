"""vpbo.geometry."""

from vpbo.geometry.angles import wrap_angle
from vpbo.geometry.curve import ClosedCurve

__all__ = [
    'ClosedCurve', 'wrap_angle',
]
