"""Track folders (vpbo.export.folder, vpbo.export.files): the f1tenth_racetracks layout, atomic writes, CLI."""


from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from helpers_export import read_map, read_raceline, world_to_pixel
from vpbo.cli import _register, cli
from vpbo.errors import ConfigError, TrackError, VpboError
from vpbo.export import (
    FREE,
    ExportError,
    check_output_directory,
    export_track,
)
from vpbo.export import files as export_files
from vpbo.raceline import Raceline, compute_raceline
from vpbo.track import Track, load_track

RES = 0.05


@pytest.fixture(scope="module")
def track() -> Track:
    return load_track("four_corners")


@pytest.fixture(scope="module")
def line(track: Track) -> Raceline:
    return compute_raceline(track)


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory, track: Track, line: Raceline) -> Path:
    out = tmp_path_factory.mktemp("export") / "maps" / "four_corners"
    export_track(track, line, out, resolution=RES, margin=1.0)
    return out


# ------------------------------------------------------------ folder layout
def test_export_writes_the_f1tenth_folder(folder: Path) -> None:
    assert sorted(p.name for p in folder.iterdir()) == [
        "four_corners_centerline.csv",
        "four_corners_map.png",
        "four_corners_map.yaml",
        "four_corners_raceline.csv",
    ]
    assert (folder / "four_corners_map.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    mode = (folder / "four_corners_map.png").stat().st_mode & 0o777
    umask = os.umask(0)
    os.umask(umask)
    assert mode == 0o666 & ~umask


# ------------------------------------------------------------------ errors
def test_export_errors_write_nothing(tmp_path: Path, track: Track, line: Raceline) -> None:
    a_file = tmp_path / "file"
    a_file.write_text("keep", encoding="utf-8")
    for target, match in ((a_file, "not a directory"), (a_file / "sub", "not a directory")):
        with pytest.raises(ExportError, match=match):
            export_track(track, line, target)
        with pytest.raises(ExportError):
            check_output_directory(target)
    assert a_file.read_text(encoding="utf-8") == "keep"
    # A destination file that is a directory: nothing else is written.
    out = tmp_path / "out"
    (out / "four_corners_map.png").mkdir(parents=True)
    with pytest.raises(ExportError, match="is a directory"):
        export_track(track, line, out)
    assert [p.name for p in out.iterdir()] == ["four_corners_map.png"]
    with pytest.raises(ConfigError):
        export_track(track, line, tmp_path / "bad", resolution=-1.0)
    assert not (tmp_path / "bad").exists()
    # A name that is no file name is refused when the track is made, before any export.
    with pytest.raises(TrackError, match="becomes part of file names"):
        Track.from_arrays("a/b", track.centerline.xy, track.w_left, track.w_right)
    assert issubclass(ExportError, VpboError)


def test_failed_write_leaves_no_files(
    tmp_path: Path, track: Track, line: Raceline, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls = {"n": 0}
    real_fsync = os.fsync

    def flaky_fsync(fd: int) -> None:
        calls["n"] += 1
        if calls["n"] == 3:
            raise OSError(28, "No space left on device")
        real_fsync(fd)

    monkeypatch.setattr(export_files.os, "fsync", flaky_fsync)
    with pytest.raises(ExportError, match="No space left"):
        export_track(track, line, tmp_path / "deep" / "out", resolution=0.2)
    assert calls["n"] == 3
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------- CLI
def _one_error_line(output: str) -> str:
    lines = output.strip().splitlines()
    assert len(lines) == 1, output
    assert lines[0].startswith("vpbo: error: ")
    return lines[0]


def test_cli_tracks_export(tmp_path: Path) -> None:
    _register()
    out = tmp_path / "Four"
    result = CliRunner().invoke(
        cli, ["tracks", "export", "four_corners", str(out), "--resolution", "0.2", "--margin", "0.5"]
    )
    assert result.exit_code == 0, result.output
    assert "0.2 m/pixel" in result.output
    img, meta = read_map(out)
    assert meta["resolution"] == 0.2
    track = load_track("four_corners")
    row, col = world_to_pixel(meta, img.shape[0], np.asarray(track.centerline.xy))
    assert np.all(img[row, col] == FREE)
    assert read_raceline(out / "four_corners_raceline.csv").shape[1] == 7
    assert load_track(out / "four_corners_centerline.csv").length == pytest.approx(track.length, rel=1e-5)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["no_such_track"], "no such track"),
        (["four_corners", "--resolution", "0"], "resolution"),
        (["four_corners", "--resolution", "-0.1"], "resolution"),
        (["four_corners", "--resolution", "nan"], "resolution"),
        (["four_corners", "--resolution", "1e-6"], "coarser resolution"),
        (["four_corners", "--margin", "-1"], "margin"),
    ],
)
def test_cli_tracks_export_errors(tmp_path: Path, args: list[str], message: str) -> None:
    _register()
    out = tmp_path / "out"
    result = CliRunner().invoke(cli, ["tracks", "export", args[0], str(out), *args[1:]])
    assert result.exit_code == 2
    assert message in _one_error_line(result.output)
    assert not out.exists()


def test_cli_tracks_export_into_a_file(tmp_path: Path) -> None:
    _register()
    a_file = tmp_path / "map"
    a_file.write_text("keep", encoding="utf-8")
    result = CliRunner().invoke(cli, ["tracks", "export", "four_corners", str(a_file)])
    assert result.exit_code == 2
    assert "not a directory" in _one_error_line(result.output)
    assert a_file.read_text(encoding="utf-8") == "keep"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map"]
