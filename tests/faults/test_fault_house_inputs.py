"""Bad track, map and vehicle inputs of issue 24 that used to give a traceback, pass silently or be refused.

Each test builds its input in a folder of its own and runs it through the
``vpbo`` command line with the corpus harness (one line on stderr, exit
status 2, nothing written), or through the library where the defect was
there. ``python tests/faults/report.py`` counts them.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from harness import CaseResult, run_case

from vpbo.errors import ConfigError, TrackError
from vpbo.track import load_track
from vpbo.track.mapfile import MAX_MAP_PIXELS, read_map
from vpbo.track.model import MAX_COORDINATE
from vpbo.vehicle import VehicleParams

MAP_YAML = ("image: {image}\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
            "occupied_thresh: 0.65\nfree_thresh: 0.196\n")


def _circle_rows(radius: float = 5.0, n: int = 40) -> list[str]:
    return [f"{radius * math.cos(2 * math.pi * i / n):.4f},{radius * math.sin(2 * math.pi * i / n):.4f},1.0,1.0"
            for i in range(n)]


def _run(tmp_path: Path, files: dict[str, str | bytes], argv: list[str]) -> CaseResult:
    """Write ``files`` into an input folder ({bad}) and run ``argv`` in an empty working folder ({tmp})."""
    inputs, work = tmp_path / "in", tmp_path / "work"
    inputs.mkdir(parents=True)
    work.mkdir()
    for name, content in files.items():
        target = inputs / name
        target.write_bytes(content) if isinstance(content, bytes) else target.write_text(content, encoding="utf-8")
    return run_case({"name": argv[0], "argv": argv}, work, folder=inputs)


def _one_line_error(result: CaseResult, *phrases: str) -> None:
    assert result.outcome == "error", result
    for phrase in phrases:
        assert phrase in result.message, result.message


# ------------------------------------------------------------------------------------- maps
def test_pgm_header_claiming_200000_squared_pixels(tmp_path: Path) -> None:
    """PIL's DecompressionBombError (4e10 pixels) becomes one TrackError naming the map file."""
    result = _run(tmp_path, {"bomb.yaml": MAP_YAML.format(image="bomb.pgm"), "bomb.pgm": b"P5\n200000 200000\n255\n"},
                  ["tracks", "from-map", "{bad}/bomb.yaml", "--out", "{tmp}/t.yaml"])
    _one_line_error(result, "bomb.yaml: image bomb.pgm has more than 100,000,000 pixels")
    with pytest.raises(TrackError, match=f"more than {MAX_MAP_PIXELS:,} pixels"):
        read_map(tmp_path / "in" / "bomb.yaml")


def test_pgm_cut_off_after_its_magic_number(tmp_path: Path) -> None:
    """A PGM that is only ``P5\\n`` (PIL: ValueError "Reached EOF while reading header")."""
    result = _run(tmp_path, {"eof.yaml": MAP_YAML.format(image="eof.pgm"), "eof.pgm": b"P5\n"},
                  ["tracks", "from-map", "{bad}/eof.yaml", "--out", "{tmp}/t.yaml"])
    _one_line_error(result, "eof.yaml: cannot read image eof.pgm (Reached EOF while reading header)")


def test_pgm_between_pil_and_vpbo_limits_is_refused_without_a_warning(tmp_path: Path) -> None:
    """1.2e8 pixels: above vpbo's limit, below PIL's error limit, where PIL only warns."""
    (tmp_path / "big.pgm").write_bytes(b"P5\n12000 10000\n255\n")
    (tmp_path / "big.yaml").write_text(MAP_YAML.format(image="big.pgm"), encoding="utf-8")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(TrackError, match=r"big.pgm has more than 100,000,000 pixels \(12000 x 10000\)"):
            read_map(tmp_path / "big.yaml")


# ----------------------------------------------------------------------------------- vehicle
def test_vehicle_mass_1e308_is_refused_with_its_range(tmp_path: Path) -> None:
    """It used to pass ``raceline`` and make ``vpbo race`` die with numpy.linalg.LinAlgError."""
    files = {"heavy.yaml": "mass: 1.0e+308\n"}
    _one_line_error(_run(tmp_path / "raceline", files, ["raceline", "oval", "--vehicle", "{bad}/heavy.yaml"]),
                    "heavy.yaml: mass: must be a number in (0, 5000], got 1e+308")
    _one_line_error(_run(tmp_path / "race", files, ["race", "--track", "oval", "--laps", "1", "--vehicle",
                                                    "{bad}/heavy.yaml", "--out", "{tmp}/race"]),
                    "heavy.yaml: mass: must be a number in (0, 5000], got 1e+308")


@pytest.mark.parametrize(("text", "field", "rule"), [
    ("inertia_z: 1e9\n", "inertia_z", "(0, 20000]"),
    ("v_max: 1e4\n", "v_max", "(0, 150]"),
    ("mu: 50\n", "mu", "(0, 3]"),
    ("b_f: 1.0e+200\n", "b_f", "(0, 100]"),
    ("accel_max: 1e6\n", "accel_max", "(0, 100]"),
    ("steer_delay: 3600\n", "steer_delay", "[0, 5]"),
])
def test_every_vehicle_number_has_an_upper_bound(tmp_path: Path, text: str, field: str, rule: str) -> None:
    p = tmp_path / "car.yaml"
    p.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        VehicleParams.from_yaml(p)
    assert str(info.value).startswith(f"{p}: {field}: must be a number in {rule}, got ")
    assert "\n" not in str(info.value)


def test_vehicle_bounds_are_closed_where_stated() -> None:
    assert VehicleParams(mass=5000.0).mass == 5000.0
    with pytest.raises(ConfigError, match=r"mass: must be a number in \(0, 5000\], got 5000.001"):
        VehicleParams(mass=5000.001)


@pytest.mark.parametrize(("text", "mass"), [("1e3", 1000.0), ("1E1", 10.0), (".5e1", 5.0), ("+4e0", 4.0)])
def test_vehicle_mass_written_1e3_is_a_number(tmp_path: Path, text: str, mass: float) -> None:
    """YAML 1.1 reads ``1e3`` as text ("expected a number, got '1e3'"); vpbo reads it as 1000."""
    p = tmp_path / "car.yaml"
    p.write_text(f"mass: {text}\ninertia_z: 5E-2\n", encoding="utf-8")
    car = VehicleParams.from_yaml(p)
    assert car.mass == mass and car.inertia_z == 0.05


def test_vehicle_mass_1e3_on_the_command_line(tmp_path: Path) -> None:
    result = _run(tmp_path, {"car.yaml": "mass: 1e1\n"}, ["raceline", "oval", "--vehicle", "{bad}/car.yaml"])
    assert result.outcome == "accepted", result


# ------------------------------------------------------------------------------------ tracks
def test_csv_typo_in_the_first_row_is_not_taken_for_a_header(tmp_path: Path) -> None:
    """``O.9`` in the first data row: it used to become the header, and its point was dropped silently."""
    rows = _circle_rows()
    bad = rows[0].replace(rows[0].split(",")[0], "O.9", 1)
    result = _run(tmp_path, {"typo.csv": "\n".join([bad, *rows[1:]]) + "\n"}, ["tracks", "info", "{bad}/typo.csv"])
    _one_line_error(result, "typo.csv: line 1, column 1 (x): not a number: 'O.9'")


def test_csv_typo_below_a_header_names_its_row_and_column(tmp_path: Path) -> None:
    rows = _circle_rows()
    rows[4] = rows[4].rsplit(",", 1)[0] + ",l.0"
    p = tmp_path / "t.csv"
    p.write_text("# a comment\nx_m, y_m, w_tr_right_m, w_tr_left_m\n" + "\n".join(rows) + "\n", encoding="utf-8")
    with pytest.raises(TrackError, match=r"t.csv: line 7, column 4 \(w_left\): not a number: 'l.0'$"):
        load_track(p)


def test_csv_header_keeps_every_point(tmp_path: Path) -> None:
    """A real header (a name in every column) is skipped and costs no point: same length with or without."""
    rows = _circle_rows()
    plain, headed = tmp_path / "plain.csv", tmp_path / "headed.csv"
    plain.write_text("\n".join(rows) + "\n", encoding="utf-8")
    headed.write_text("x_m,y_m,w_tr_right_m,w_tr_left_m\n" + "\n".join(rows) + "\n", encoding="utf-8")
    a, b = load_track(plain), load_track(headed)
    assert a.length == b.length
    # the 40-gon inscribed in r = 5 m: 40 * 2 * 5 * sin(pi / 40) = 31.38 m; the spline through it a little longer
    assert 31.38 < a.length < 31.45


def test_csv_first_row_with_one_name_and_three_numbers_is_data(tmp_path: Path) -> None:
    rows = _circle_rows()
    p = tmp_path / "half.csv"
    p.write_text("x,0.0,1.0,1.0\n" + "\n".join(rows) + "\n", encoding="utf-8")
    with pytest.raises(TrackError, match=r"line 1, column 1 \(x\): not a number: 'x'"):
        load_track(p)


def test_csv_with_huge_coordinates_is_refused_before_any_overflow(tmp_path: Path) -> None:
    """It used to report "inf m ... inf nodes" after a numpy overflow warning."""
    rows = [f"{x * 1e300:.6g},{y * 1e300:.6g},1,1" for x, y in
            (map(float, r.split(",")[:2]) for r in _circle_rows())]
    p = tmp_path / "huge.csv"
    p.write_text("\n".join(rows) + "\n", encoding="utf-8")
    with warnings.catch_warnings(), np.errstate(all="raise"):
        warnings.simplefilter("error")
        with pytest.raises(TrackError) as info:
            load_track(p)
    assert str(info.value) == (f"{p}: centerline point 0 (5e+300, 0.0) is beyond the {MAX_COORDINATE:g} m "
                               "accepted for a coordinate")
    result = _run(tmp_path / "cli", {"huge.csv": p.read_text()}, ["tracks", "info", "{bad}/huge.csv"])
    _one_line_error(result, "huge.csv: centerline point 0", "beyond the 1e+07 m accepted")
    assert "inf" not in result.message


def test_track_width_beyond_the_coordinate_bound(tmp_path: Path) -> None:
    p = tmp_path / "wide.csv"
    p.write_text("\n".join(r.rsplit(",", 1)[0] + ",1e9" for r in _circle_rows()) + "\n", encoding="utf-8")
    with pytest.raises(TrackError, match=r"width_left must be in \(0, 1e\+07\] m, got 1000000000.0 at point 0"):
        load_track(p)


def test_the_fault_report_counts_these_tests() -> None:
    import report

    assert Path(__file__).resolve() in report.defect_test_files()
