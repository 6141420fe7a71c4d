"""Dask for real: ``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1, one killed mid-run."""

from __future__ import annotations

from pathlib import Path

import pytest
from dask_cases import dask, run_dask_kill


@pytest.mark.slow
def test_tune_on_separate_dask_processes_survives_a_killed_worker(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    if not dask():
        pytest.skip("the dask command is not installed")
    run = run_dask_kill(tmp_path, iterations=20)
    assert run.killed, "the worker was never killed"
    assert run.result.outcome == "accepted", (run.result, run.worker_log)
    assert run.evaluations == 20 and run.lost == 0 and run.duplicated == 0
    assert run.workers >= 2
