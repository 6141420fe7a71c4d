"""vpbo.export."""

from vpbo.export.f1tenth import (
    CENTERLINE_HEADER,
    RACELINE_COLUMNS,
    RACELINE_UNITS,
    PsiZero,
    centerline_csv_text,
    centerline_path_beside,
    f1tenth_centerline_text,
    f1tenth_raceline_text,
    write_centerline_csv,
    write_f1tenth_centerline,
    write_f1tenth_csvs,
    write_f1tenth_raceline,
)
from vpbo.export.files import ExportError, check_output_directory
from vpbo.export.folder import TrackExport, export_track
from vpbo.export.rosmap import FREE, FREE_THRESH, MAX_PIXELS, OCCUPIED, OCCUPIED_THRESH, OccupancyMap, occupancy_grid

__all__ = [
    'CENTERLINE_HEADER', 'ExportError', 'FREE', 'FREE_THRESH', 'MAX_PIXELS', 'OCCUPIED', 'OCCUPIED_THRESH',
    'OccupancyMap', 'PsiZero', 'RACELINE_COLUMNS', 'RACELINE_UNITS', 'TrackExport', 'centerline_csv_text',
    'centerline_path_beside', 'check_output_directory', 'export_track', 'f1tenth_centerline_text',
    'f1tenth_raceline_text', 'occupancy_grid', 'write_centerline_csv', 'write_f1tenth_centerline',
    'write_f1tenth_csvs', 'write_f1tenth_raceline',
]
