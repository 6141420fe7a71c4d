"""vpbo.raceline."""

from vpbo.raceline.mincurv import min_curvature_offsets
from vpbo.raceline.model import CSV_HEADER, Raceline, RacelineKind, compute_raceline
from vpbo.raceline.velocity import velocity_profile

__all__ = [
    'CSV_HEADER', 'Raceline', 'RacelineKind', 'compute_raceline', 'min_curvature_offsets', 'velocity_profile',
]
