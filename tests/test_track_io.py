"""Track files (vpbo.track.io): YAML and CSV round trips, loading by name or path, bad files, CLI."""


from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from helpers_track import circle_points, load_error, yaml_track
from vpbo.cli import _register, cli
from vpbo.errors import TrackError
from vpbo.export import write_centerline_csv
from vpbo.track import Track, builtin_track_names, load_track


def test_yaml_and_csv_round_trip(tmp_path: Path) -> None:
    t = load_track("four_corners")
    t.to_yaml(tmp_path / "a.yaml")
    write_centerline_csv(t, tmp_path / "a.csv")
    for loaded in (Track.from_file(tmp_path / "a.yaml"), load_track(tmp_path / "a.csv")):
        assert len(loaded.centerline.s) == len(t.centerline.s)
        assert loaded.length == pytest.approx(t.length, abs=1e-5)
        np.testing.assert_allclose(loaded.centerline.xy, t.centerline.xy, atol=1e-5)
        np.testing.assert_allclose(loaded.w_left, t.w_left, atol=1e-6)
    assert Track.from_yaml(tmp_path / "a.yaml").name == "four_corners"


def test_csv_header_comments_whitespace(tmp_path: Path) -> None:
    pts = circle_points(5.0, 24)
    lines = ["# a comment", "x_m, y_m, w_tr_right_m, w_tr_left_m", ""]
    lines += [f" {x:.6f} , {y:.6f},0.8 , 1.2  # point" for x, y in pts]
    (tmp_path / "c.csv").write_text("\n".join(lines) + "\n")
    t = Track.from_csv(tmp_path / "c.csv")
    assert t.name == "c"
    np.testing.assert_allclose(t.w_right, 0.8)
    np.testing.assert_allclose(t.w_left, 1.2)


def test_load_track_by_name_and_path(tmp_path: Path) -> None:
    assert load_track("oval").source == "builtin:oval"
    p = yaml_track(tmp_path / "x.yaml", circle_points(5.0, 16))
    assert load_track(str(p)).source == str(p)
    with pytest.raises(TrackError, match="four_corners, oval, technical"):
        load_track("no_such_track")


def test_builtin_names() -> None:
    assert builtin_track_names() == ["four_corners", "oval", "technical"]


def test_bad_missing_file(tmp_path: Path) -> None:
    with pytest.raises(TrackError, match="missing.yaml"):
        Track.from_yaml(tmp_path / "missing.yaml")
    with pytest.raises(TrackError, match="no such track file"):
        load_track(tmp_path / "missing.yaml")


def test_bad_unreadable_bytes(tmp_path: Path) -> None:
    p = tmp_path / "bytes.yaml"
    p.write_bytes(b"name: \xff\xfe\x00bad\n")
    load_error(p, "cannot read")
    q = tmp_path / "bytes.csv"
    q.write_bytes(b"\xff\xfe1,2,3,4\n")
    load_error(q, "cannot read")


def test_bad_yaml_syntax(tmp_path: Path) -> None:
    p = tmp_path / "syntax.yaml"
    p.write_text("name: [unclosed\ncenterline: 3\n")
    load_error(p, "not valid YAML")


def test_bad_not_a_mapping(tmp_path: Path) -> None:
    p = tmp_path / "list.yaml"
    p.write_text("- 1\n- 2\n")
    load_error(p, "expected a mapping")


def test_bad_unknown_key(tmp_path: Path) -> None:
    p = yaml_track(tmp_path / "unknown.yaml", circle_points(5, 16), extra="widht: 3\n")
    load_error(p, "unknown key 'widht'")


def test_bad_missing_field(tmp_path: Path) -> None:
    p = tmp_path / "nowidth.yaml"
    p.write_text("name: x\nwidth_left: 1\ncenterline: [[0, 0], [1, 0], [1, 1], [0, 1]]\n")
    load_error(p, "missing required field 'width_right'")


def test_bad_point_shape(tmp_path: Path) -> None:
    p = tmp_path / "shape.yaml"
    p.write_text("width_left: 1\nwidth_right: 1\ncenterline: [[0, 0], [5, 0, 1], [5, 5], [0, 5]]\n")
    load_error(p, "point 1 must be [x, y]")


def test_bad_non_finite(tmp_path: Path) -> None:
    pts = circle_points(5, 16).tolist()
    p = yaml_track(tmp_path / "nan.yaml", pts)
    text = p.read_text().replace(repr(float(pts[3][0])), ".nan", 1)
    p.write_text(text)
    load_error(p, "non-finite")
    q = yaml_track(tmp_path / "infw.yaml", pts, wl=".inf")
    load_error(q, "non-finite")


def test_bad_width_list_length(tmp_path: Path) -> None:
    p = yaml_track(tmp_path / "wlen.yaml", circle_points(5, 16), wl=[1.0] * 15)
    load_error(p, "width_left has 15 values but the centerline has 16 points")


def test_bad_open_centerline(tmp_path: Path) -> None:
    p = yaml_track(tmp_path / "open.yaml", circle_points(5, 16), extra="closed: false\n")
    load_error(p, "open centerline")


def test_bad_csv_columns(tmp_path: Path) -> None:
    p = tmp_path / "cols.csv"
    p.write_text("x,y,w_right,w_left\n0,0,1,1\n1,0,1\n")
    load_error(p, "line 3: expected 4 comma-separated values")


def test_bad_suffix(tmp_path: Path) -> None:
    p = tmp_path / "track.txt"
    p.write_text("0,0,1,1\n")
    load_error(p, "unknown track file type")


def test_cli_bad_track_one_line_exit_2(tmp_path: Path) -> None:
    _register()
    p = yaml_track(tmp_path / "cli_bad.yaml", circle_points(5, 16), extra="bogus: 1\n")
    result = CliRunner().invoke(cli, ["tracks", "info", str(p)])
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1
    assert (
        lines[0].startswith("vpbo: error: ") and "cli_bad.yaml" in lines[0] and "bogus" in lines[0]
    )


def test_cli_lists_builtins() -> None:
    _register()
    for args in (["tracks"], ["tracks", "list"]):
        result = CliRunner().invoke(cli, args)
        assert result.exit_code == 0, result.output
        for name in ("four_corners", "oval", "technical"):
            assert name in result.stdout
        assert f"{load_track('four_corners').length:.2f}" in result.stdout
