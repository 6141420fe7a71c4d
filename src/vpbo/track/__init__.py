"""vpbo.track."""

from vpbo.track.catalog import load_track, suite_track_names
from vpbo.track.circuits import circuit_suite, generate_circuit
from vpbo.track.frommap import MapTrack, track_from_map
from vpbo.track.generate import Layout, Straight, Turn, builtin_layouts, centerline_from_segments, generate_track
from vpbo.track.io import builtin_track_names
from vpbo.track.mapfile import MapFile, read_map
from vpbo.track.model import Track

__all__ = [
    'Layout', 'MapFile', 'MapTrack', 'Straight', 'Track', 'Turn', 'builtin_layouts', 'builtin_track_names',
    'centerline_from_segments', 'circuit_suite', 'generate_circuit', 'generate_track', 'load_track', 'read_map',
    'suite_track_names', 'track_from_map',
]
