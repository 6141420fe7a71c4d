"""A tuning run on separate ``dask scheduler`` / ``dask worker`` processes with one worker killed mid-run."""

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
from dataclasses import dataclass
from pathlib import Path

from harness import CaseResult, run_case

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



@dataclass
class DaskRun:
    """What the run gave: the CLI's outcome, the log's counts and the workers seen."""

    result: CaseResult
    killed: bool
    evaluations: int
    lost: int
    duplicated: int
    workers: int
    worker_log: str


def dask() -> str:
    """The ``dask`` command beside this Python, or on the PATH, or ``""``."""
    return _dask()


def run_dask_kill(tmp_path: Path, iterations: int = 20) -> DaskRun:
    """Start a scheduler and two workers on 127.0.0.1, tune ``iterations`` evaluations, kill worker 0 mid-run."""
    dask = _dask()
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "3"}
    procs: list[subprocess.Popen] = []
    logs = tmp_path / "logs"
    logs.mkdir(parents=True)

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

        def both_logged(log: Path) -> bool:
            """At least 4 evaluations logged, by both workers (on a loaded machine one may start late)."""
            if not log.exists():
                return False
            lines = [ln for ln in log.read_bytes().splitlines() if ln.strip()]
            seen = set()
            for ln in lines:
                try:
                    seen.add(json.loads(ln).get("worker"))
                except ValueError:  # a line being written
                    continue
            return len(lines) >= 4 and len(seen) >= 2

        def kill_when_busy() -> None:
            deadline = time.monotonic() + 300
            while time.monotonic() < deadline:
                log = out / LOG_NAME
                if both_logged(log):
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
            "tune", "four_corners", "--iterations", str(iterations), "--validate-laps", "0", "--config", str(cfg),
            "--out", str(out), "--scheduler", address, "--workers", "2"]}, work, deadline=600)
        killer.join(5)
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
            p.wait(10)
    records = read_log(out / LOG_NAME).records
    iterations_seen = [r.iteration for r in records]
    lost = len(set(range(1, iterations + 1)) - set(iterations_seen))
    asked = [r.asked for r in records]
    points = [json.dumps(r.x, sort_keys=True) for r in records]
    duplicated = (len(asked) - len(set(asked))) + (len(points) - len(set(points)))
    return DaskRun(result, bool(killed), len(records), lost, duplicated, len({r.worker for r in records}),
                   (logs / "worker0.out").read_text()[-2000:])
