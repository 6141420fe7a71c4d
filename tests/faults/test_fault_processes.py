"""Process faults: a worker killed mid-evaluation, a θ that kills every worker, kill -9 of the main process."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import pytest
from process_cases import kill_main_series, make_study

from vpbo.tuning.executors import ProcessPool
from vpbo.tuning.log import read_log

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads processes from Linux /proc")


def _kill_one_worker_when_busy(pool: ProcessPool, study_holder: list, done: threading.Event) -> None:
    while not done.is_set():
        study = study_holder[0] if study_holder else None
        procs = list(getattr(pool._pool, "_processes", {}) or {})
        if study is not None and study.n_evaluations >= 1 and procs:
            time.sleep(0.15)  # inside the next evaluations (0.5 s each)
            os.kill(procs[0], signal.SIGKILL)
            return
        time.sleep(0.02)


def test_worker_killed_mid_evaluation_is_retried_and_the_run_goes_on(tmp_path: Path) -> None:
    warnings: list[str] = []
    pool = ProcessPool(2)
    done = threading.Event()
    holder: list = []
    killer = threading.Thread(target=_kill_one_worker_when_busy, args=(pool, holder, done), daemon=True)
    try:
        with make_study(tmp_path / "run", resume=False, seconds=0.5, on_warning=warnings.append) as study:
            holder.append(study)
            killer.start()
            result = study.run(8, pool, 2)
    finally:
        done.set()
        pool.shutdown(wait=True, cancel_futures=True)
    records = read_log(tmp_path / "run" / "evaluations.jsonl").records
    assert len(records) == len(result.history) == 8
    assert [r.iteration for r in records] == list(range(1, 9))
    assert len({r.asked for r in records}) == 8  # none lost, none twice
    assert all(r.ok for r in records)  # the killed evaluations succeeded on their second try
    assert pool.restarts == 1
    assert any("evaluating it again, alone" in w for w in warnings)


def test_a_point_that_kills_its_worker_every_time_is_recorded_failed(tmp_path: Path) -> None:
    warnings: list[str] = []
    pool = ProcessPool(2)
    try:
        with make_study(tmp_path / "run", resume=False, seconds=0.1, poison_first=True,
                        on_warning=warnings.append) as study:
            study.run(5, pool, 2)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    records = read_log(tmp_path / "run" / "evaluations.jsonl").records
    assert len(records) == 5 and len({r.asked for r in records}) == 5
    poisoned = [r for r in records if r.asked == 1]
    assert len(poisoned) == 1 and poisoned[0].failed and poisoned[0].reason.startswith("worker died")
    assert sum(r.failed for r in records) == 1
    assert any("recorded as failed" in w for w in warnings)
    # A resume does not evaluate the poisoned point again: the log is complete.
    with make_study(tmp_path / "run", resume=True, seconds=0.1, poison_first=True) as again:
        assert again.run(5).history == tuple(records)


@pytest.mark.slow
def test_kill_minus_9_of_the_main_process_loses_nothing_and_leaves_no_process(tmp_path: Path) -> None:
    counts = kill_main_series(tmp_path, kills=4, iterations=20, seed=17, workers=2, seconds=0.4)
    assert counts.kills == 4
    assert (counts.lost, counts.duplicated, counts.corrupt, counts.orphans) == (0, 0, 0, 0)
    assert counts.evaluations == 20


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGKILL])
def test_vpbo_tune_leaves_no_process_behind(tmp_path: Path, signum: int) -> None:
    """A real ``vpbo tune --workers 2``: SIGTERM exits 143 with summary.json; after either signal no process is left."""
    import subprocess
    import sys

    from process_cases import _running, descendants

    cfg = tmp_path / "tune.yaml"
    cfg.write_text("optimizer: {n_initial: 3, seed: 4}\nlaps: {warmup: 1, timed: 1}\n")
    out = tmp_path / "run"
    vpbo = Path(sys.executable).with_name("vpbo")
    proc = subprocess.Popen([str(vpbo), "tune", "four_corners", "--workers", "2", "--iterations", "50",
                             "--validate-laps", "0", "--config", str(cfg), "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        log = out / "evaluations.jsonl"
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not (log.exists() and log.read_bytes().count(b"\n") >= 1):
            time.sleep(0.05)
        family = descendants(proc.pid)
        assert len(family) >= 3  # forkserver, resource tracker and the workers
        os.kill(proc.pid, signum)
        code = proc.wait(60)
        end = time.monotonic() + 5
        while time.monotonic() < end and any(_running(p) for p in family):
            time.sleep(0.1)
        assert [p for p in family if _running(p)] == []
    finally:
        if proc.poll() is None:
            proc.kill()
    if signum == signal.SIGTERM:
        assert code == 143 and "terminated after" in (proc.stderr.read() if proc.stderr else "")
        assert (out / "summary.json").is_file()
    records = read_log(out / "evaluations.jsonl").records
    assert len(records) >= 1 and len({r.asked for r in records}) == len(records)
