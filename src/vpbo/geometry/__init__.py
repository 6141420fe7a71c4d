"""vpbo.geometry."""

from vpbo.geometry.angles import wrap_angle, wrap_offset
from vpbo.geometry.curve import ClosedCurve

__all__ = [
    'ClosedCurve', 'wrap_angle', 'wrap_offset',
]
