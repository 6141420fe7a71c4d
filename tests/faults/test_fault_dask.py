"""Dask for real: ``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1, one killed mid-run."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from harness import run_case

from vpbo.tuning.log import LOG_NAME, read_log

CONFIG = """\
start_from_default: true
optimizer: {n_initial: 4, seed: 2, n_candidates: 256, n_restarts_optimizer: 0}
laps: {warmup: 1, timed: 1}
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _dask() -> str:
    exe = Path(sys.executable).with_name("dask")
    return str(exe) if exe.exists() else (shutil.which("dask") or "")


def _wait_for_workers(address: str, n: int, timeout: float = 90.0) -> None:
    from distributed import Client

    with Client(address, timeout="30s") as client:
        client.wait_for_workers(n, timeout=timeout)


@pytest.mark.slow
def test_tune_on_separate_dask_processes_survives_a_killed_worker(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    dask = _dask()
    if not dask:
        pytest.skip("the dask command is not installed")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "3"}
    procs: list[subprocess.Popen] = []
    logs = tmp_path / "logs"
    logs.mkdir()

    def start(args: list[str], name: str) -> subprocess.Popen:
        p = subprocess.Popen([dask, *args], stdout=open(logs / f"{name}.out", "w"), stderr=subprocess.STDOUT,
                             env=env, start_new_session=True)
        procs.append(p)
        return p

    try:
        start(["scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"], "scheduler")
        workers = [start(["worker", address, "--host", "127.0.0.1", "--nthreads", "1", "--no-nanny",
                          "--no-dashboard", "--name", f"w{i}"], f"worker{i}") for i in range(2)]
        _wait_for_workers(address, 2)
        cfg = tmp_path / "tune.yaml"
        cfg.write_text(CONFIG)
        out = tmp_path / "run"
        killed: list[int] = []

        def kill_when_busy() -> None:
            deadline = time.monotonic() + 300
            while time.monotonic() < deadline:
                log = out / LOG_NAME
                if log.exists() and log.read_bytes().count(b"\n") >= 4:
                    time.sleep(0.3)  # inside the next evaluation of each worker
                    os.kill(workers[0].pid, signal.SIGKILL)
                    killed.append(workers[0].pid)
                    return
                time.sleep(0.05)

        killer = threading.Thread(target=kill_when_busy, daemon=True)
        killer.start()
        work = tmp_path / "work"
        work.mkdir()
        result = run_case({"name": "tune on dask", "argv": [
            "tune", "four_corners", "--iterations", "20", "--validate-laps", "0", "--config", str(cfg),
            "--out", str(out), "--scheduler", address, "--workers", "2"]}, work, deadline=600)
        killer.join(5)
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
            p.wait(10)
    assert killed, "the worker was never killed"
    assert result.outcome == "accepted", (result, (logs / "worker0.out").read_text()[-2000:])
    records = read_log(out / LOG_NAME).records
    assert [r.iteration for r in records] == list(range(1, 21))  # none lost
    assert len({r.asked for r in records}) == 20  # none evaluated twice into the log
    assert len({json.dumps(r.x, sort_keys=True) for r in records}) == 20
    workers_seen = {r.worker for r in records}
    assert len(workers_seen) >= 2 and all("Dask" in w for w in workers_seen)
