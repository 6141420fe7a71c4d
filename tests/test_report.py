"""``vpbo report``: the HTML page of a race and of a tuning run, checked as text and, when Chromium is installed,
rendered in headless Chromium."""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from conftest import Bowl
from vpbo import cli
from vpbo.bo import OptimizerConfig
from vpbo.errors import LogError
from vpbo.race import RaceLog, make_setup
from vpbo.track import load_track
from vpbo.tuning.problem import TuningProblem
from vpbo.tuning.result import REPORT_NAME
from vpbo.tuning.settings import TuningSettings
from vpbo.tuning.study import TuningStudy
from vpbo.tuning.validation import Candidate, Validation, write_validation
from vpbo.viz.report import race_report_from_dir, report_for_dir
from vpbo.viz.report_tuning import tuning_report

CHROMIUM = next((p for p in (os.environ.get("VPBO_CHROMIUM"), "/usr/bin/chromium", shutil.which("chromium"),
                             shutil.which("chromium-browser"), shutil.which("google-chrome")) if p and
                 os.path.isfile(p)), None)


def _invoke(args: list[str]):
    cli._register()
    return CliRunner().invoke(cli.cli, args)


@pytest.fixture(scope="module")
def race_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("race")
    r = _invoke(["race", "--laps", "2", "--out", str(out), "--report", "--quiet"])
    assert r.exit_code == 0, r.output
    return out


@pytest.fixture(scope="module")
def tune_dir(tmp_path_factory) -> Path:
    """A tuning run of 14 evaluations of the bowl function, validated on its second best."""
    out = tmp_path_factory.mktemp("tune")
    settings = TuningSettings(optimizer=OptimizerConfig(n_initial=4, n_candidates=256, n_restarts_optimizer=0,
                                                        n_refine=1, seed=2))
    setup = make_setup(load_track("four_corners"), "vpmpcc")
    space = TuningProblem.from_settings(setup, settings).space
    with TuningStudy(setup, settings, out, evaluator=Bowl(space)) as study:
        result = study.run(14)
        study.write_outputs()
    ok = sorted((r for r in result.history if r.ok), key=lambda r: r.J)
    cands = (Candidate(ok[0].iteration, ok[0].J, 4, "off_track", 8.6),
             Candidate(ok[1].iteration, ok[1].J, 25, None, 8.7))
    write_validation(out, result, Validation(ok[1], 25, cands, True))
    return out


def _text(page: str) -> str:
    """The page's text without tags and embedded images."""
    return re.sub(r"\s+", " ", re.sub(r"<[^>]+>", " ", re.sub(r"src='data:[^']*'", "", page)))


def _images(page: str) -> list[bytes]:
    return [base64.b64decode(m) for m in re.findall(r"src='data:image/png;base64,([^']+)'", page)]


def test_race_log_round_trips_through_its_files(race_dir: Path) -> None:
    log = RaceLog.load(race_dir)
    summary = json.loads((race_dir / "summary.json").read_text())
    assert log.summary()["laps_completed"] == 2 == summary["summary"]["laps_completed"]
    assert [lap.lap_time for lap in log.laps] == [lap["lap_time"] for lap in summary["laps"]]
    assert log.laps[0].failure is None and log.controller == "vpmpcc" and log.track == "four_corners"
    assert log.samples.shape[1] == 16 and log.samples.shape[0] > 100
    with pytest.raises(LogError, match="not a race's output directory"):
        RaceLog.load(race_dir / "nowhere")


def test_race_report_holds_the_metrics_laps_and_figures(race_dir: Path) -> None:
    page = (race_dir / REPORT_NAME).read_text(encoding="utf-8")
    log = RaceLog.load(race_dir)
    best = min(lap.lap_time for lap in log.laps)
    text = _text(page)
    assert "<title>vpbo race: vpmpcc on four_corners</title>" in page
    assert f"best lap time {best:.3f} s" in text and "2/2 laps completed" in text
    assert "vehicle limits (full grip)" in text and "Laps" in text and "friction limit on" in text
    images = _images(page)
    assert len(images) == 4 and all(im[:8] == b"\x89PNG\r\n\x1a\n" for im in images)
    assert "http://" not in page.replace("http://www.w3.org", "") and "<script" not in page  # self-contained
    again = race_report_from_dir(race_dir).html()  # rebuilt from the files: the same page, four figures
    assert re.findall(r"<h2[^>]*>[^<]*</h2>", again) == re.findall(r"<h2[^>]*>[^<]*</h2>", page)
    assert re.search(r"<p class='key' id='key'>[^<]*</p>", again).group(0) in page
    assert len(_images(again)) == 4


def test_tuning_report_holds_every_section(tune_dir: Path) -> None:
    page = tuning_report(tune_dir).html()
    text = _text(page)
    for heading in ("Summary", "θ of the best and validated evaluations", "Convergence", "Parameter importance",
                    "Slices", "Parallel coordinates", "Failure reasons over the iterations", "Validation races",
                    "Evaluations", "Settings and versions"):
        assert "<h2 id='s" in page and f">{heading}</h2>" in page, heading
    validation = json.loads((tune_dir / "validation.json").read_text())
    assert f"best.json: iteration {validation['chosen_iteration']}, validated over 25 laps" in text
    assert "shipped θ (four_corners)" in text and "off_track" in text
    assert len(_images(page)) == 5  # convergence, importance, slices, parallel coordinates, outcomes


def test_report_command_writes_one_file_or_one_error(tune_dir: Path, tmp_path: Path) -> None:
    target = tmp_path / "r.html"
    r = _invoke(["report", str(tune_dir), "--out", str(target), "--quiet"])
    assert r.exit_code == 0 and r.stdout.strip() == f"report: {target}"
    assert target.read_text(encoding="utf-8").startswith("<!DOCTYPE html>")
    empty = tmp_path / "empty"
    empty.mkdir()
    r = _invoke(["report", str(empty)])
    assert r.exit_code == 2
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("vpbo: error:") and "neither a tuning run" in lines[0]
    assert list(empty.iterdir()) == []
    with pytest.raises(LogError, match="not a directory"):
        report_for_dir(tmp_path / "missing")
    (empty / "settings.json").write_text("{}")
    (empty / "evaluations.jsonl").write_text("")
    r = _invoke(["report", str(empty), "--quiet"])
    assert r.exit_code == 2 and r.output.startswith("vpbo: error:") and len(r.output.splitlines()) == 1
    assert "settings.json: not a valid settings file" in r.output and not (empty / "report.html").exists()


def _render(page: Path, tmp_path: Path) -> tuple[str, np.ndarray]:
    """The DOM after rendering and a screenshot as an RGB array, from headless Chromium."""
    from PIL import Image

    base = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
            f"--user-data-dir={tmp_path / 'profile'}", "--window-size=1200,3000"]
    url = page.resolve().as_uri()
    shot = tmp_path / "shot.png"
    dom = subprocess.run([*base, f"--screenshot={shot}", "--dump-dom", url], capture_output=True, text=True,
                         timeout=120, check=True).stdout
    return dom, np.asarray(Image.open(shot).convert("RGB"))


def _assert_rendered(pixels: np.ndarray) -> None:
    """Not blank: dark text and coloured figure pixels on the page."""
    assert pixels.shape[0] >= 1000 and pixels.shape[1] >= 1000
    grey = pixels.mean(axis=2)
    assert (grey < 80).mean() > 0.002  # text and lines
    spread = pixels.max(axis=2).astype(int) - pixels.min(axis=2).astype(int)
    assert (spread > 60).mean() > 0.003  # colour: the figures drew
    packed = (pixels[..., 0].astype(np.int32) << 16) | (pixels[..., 1].astype(np.int32) << 8) | pixels[..., 2]
    assert np.unique(packed).size > 200  # many colours, not a flat page


def test_a_blank_page_does_not_pass_as_rendered() -> None:
    white = np.full((1600, 1200, 3), 255, dtype=np.uint8)
    with pytest.raises(AssertionError):
        _assert_rendered(white)
    white[100:140, 50:600] = 20  # a title alone, no figure
    with pytest.raises(AssertionError):
        _assert_rendered(white)


@pytest.mark.skipif(CHROMIUM is None, reason="no chromium binary (Debian package chromium)")
def test_race_report_renders_in_chromium(race_dir: Path, tmp_path: Path) -> None:
    dom, pixels = _render(race_dir / REPORT_NAME, tmp_path)
    best = min(lap.lap_time for lap in RaceLog.load(race_dir).laps)
    assert "<title>vpbo race: vpmpcc on four_corners</title>" in dom
    assert f"best lap time {best:.3f} s" in dom
    _assert_rendered(pixels)


@pytest.mark.skipif(CHROMIUM is None, reason="no chromium binary (Debian package chromium)")
def test_tuning_report_renders_in_chromium(tune_dir: Path, tmp_path: Path) -> None:
    page = tuning_report(tune_dir).save(tmp_path / "report.html")
    dom, pixels = _render(page, tmp_path)
    summary = json.loads((tune_dir / "summary.json").read_text())
    assert "vpbo tune: vpmpcc on four_corners, objective ofr" in dom
    assert f"best J {summary['best']['J']:.4f} (iteration {summary['best']['iteration']})" in dom
    _assert_rendered(pixels)
