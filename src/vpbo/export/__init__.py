"""vpbo.export."""

from vpbo.export.f1tenth import (
    CENTERLINE_HEADER,
    FREE,
    FREE_THRESH,
    MAX_PIXELS,
    OCCUPIED,
    OCCUPIED_THRESH,
    RACELINE_COLUMNS,
    RACELINE_UNITS,
    ExportError,
    OccupancyMap,
    PsiZero,
    TrackExport,
    centerline_path_beside,
    check_output_directory,
    export_track,
    f1tenth_centerline_text,
    f1tenth_raceline_text,
    occupancy_grid,
    write_f1tenth_centerline,
    write_f1tenth_csvs,
    write_f1tenth_raceline,
)

__all__ = [
    'CENTERLINE_HEADER', 'ExportError', 'FREE', 'FREE_THRESH', 'MAX_PIXELS', 'OCCUPIED', 'OCCUPIED_THRESH',
    'OccupancyMap', 'PsiZero', 'RACELINE_COLUMNS', 'RACELINE_UNITS', 'TrackExport', 'centerline_path_beside',
    'check_output_directory', 'export_track', 'f1tenth_centerline_text', 'f1tenth_raceline_text',
    'occupancy_grid', 'write_f1tenth_centerline', 'write_f1tenth_csvs', 'write_f1tenth_raceline',
]
