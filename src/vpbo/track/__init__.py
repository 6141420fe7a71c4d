"""vpbo.track."""

from vpbo.track.generate import Layout, Straight, Turn, builtin_layouts, centerline_from_segments, generate_track
from vpbo.track.model import Track, builtin_track_names, load_track

__all__ = [
    'Layout', 'Straight', 'Track', 'Turn', 'builtin_layouts', 'builtin_track_names',
    'centerline_from_segments', 'generate_track', 'load_track',
]
