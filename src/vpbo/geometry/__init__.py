"""vpbo.geometry."""

from vpbo.geometry.curve import ClosedCurve

__all__ = [
    'ClosedCurve',
]
