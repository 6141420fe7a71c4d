"""Tuning on Dask: a local cluster through ``vpbo tune --scheduler``, and the error without Dask."""

from __future__ import annotations

import sys

import pytest
from click.testing import CliRunner

from vpbo import cli
from vpbo.planner.theta import ParamsFile
from vpbo.tuning.log import LOG_NAME, read_log


def _invoke(args: list[str]):
    cli._register()
    return CliRunner().invoke(cli.cli, args)


def _tune(args):
    """``vpbo tune`` without the final validation races."""
    return _invoke(["tune", "--validate-laps", "0", *args])


def _error_line(result) -> str:
    lines = [ln for ln in result.output.splitlines() if ln.startswith("vpbo: error:")]
    assert len(lines) == 1, result.output
    return lines[0]


def test_cli_scheduler_without_distributed_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)
    r = _tune(["four_corners", "--out", str(tmp_path / "o"), "--iterations", "1",
                 "--scheduler", "tcp://127.0.0.1:1"])
    assert r.exit_code == 2 and "distributed" in _error_line(r)


REAL_CONFIG = """\
start_from_default: true
optimizer: {n_initial: 2, seed: 1}
laps: {warmup: 1, timed: 2}
"""


@pytest.mark.slow
def test_cli_on_a_local_dask_cluster(tmp_path):
    distributed = pytest.importorskip("distributed")
    cfg = tmp_path / "tune.yaml"
    cfg.write_text(REAL_CONFIG)
    out = tmp_path / "run"
    with distributed.LocalCluster(n_workers=1, processes=False, threads_per_worker=1,
                                  dashboard_address=None) as cluster:
        r = _tune(["four_corners", "--iterations", "2", "--out", str(out), "--config", str(cfg),
                     "--scheduler", cluster.scheduler_address])
    assert r.exit_code == 0, r.output
    records = read_log(out / LOG_NAME).records
    assert len(records) == 2 and all("Dask" in r.worker for r in records)
    ParamsFile.load(out / "best.json")
