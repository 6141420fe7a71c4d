"""Run the whole fault suite at full size and write ``docs/reliability.md``.

    python tests/faults/report.py            # about 10 minutes on 2 cores

The tests of ``tests/faults/`` run the same cases at a smaller size; this
script runs 20 kills, 50 concurrent cold builds and every bad input, and
writes the counts with the machine they were measured on. It also runs the
tests of the defects found with bad inputs, one file per area
(``test_fault_<area>_inputs.py``), and counts them.
"""

from __future__ import annotations

import os
import platform
import signal
import subprocess
import sys
import tempfile
import time
import tracemalloc
from collections import Counter
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
ROOT = HERE.parents[1]
DOC = ROOT / "docs" / "reliability.md"

from cache_cases import build_template, concurrent_cold_builds, run_tamper_case, tamper_cases  # noqa: E402
from dask_cases import dask, run_dask_kill  # noqa: E402
from harness import BAD, load_cases, run_corpus  # noqa: E402
from process_cases import descendants, kill_main_series, make_study  # noqa: E402
from test_fault_house_outputs import run_refused  # noqa: E402

KILLS = 20
COLD_TRIALS = 50
CLI_KILLS = 5


def defect_test_files() -> list[Path]:
    """The files of defect tests: ``test_fault_<area>_inputs.py`` beside the corpus test."""
    return sorted(p for p in HERE.glob("test_fault_*_inputs.py") if p.name != "test_fault_inputs.py")


def run_defect_tests(work: Path, files: list[Path]) -> dict[str, Counter[str]]:
    """Run ``files`` with pytest; file name -> counts of ``passed``, ``failed`` and ``skipped`` tests."""
    import xml.etree.ElementTree as ET

    counts: dict[str, Counter[str]] = {p.name: Counter() for p in files}
    if not files:
        return counts
    report = work / "defects.xml"
    subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", f"--junitxml={report}",
                    *map(str, files)], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    for case in ET.parse(report).iter("testcase"):
        name = case.get("classname", "").rsplit(".", 1)[-1] + ".py"
        outcome = ("failed" if case.find("failure") is not None or case.find("error") is not None
                   else "skipped" if case.find("skipped") is not None else "passed")
        counts.setdefault(name, Counter())[outcome] += 1
    return counts


def _cli_kills(work: Path, kills: int) -> tuple[int, int]:
    """kill -9 of a real ``vpbo tune four_corners --workers 2`` after its first evaluation; (kills, orphans)."""
    orphans = 0
    work.mkdir(parents=True, exist_ok=True)
    cfg = work / "tune.yaml"
    cfg.write_text("optimizer: {n_initial: 3, seed: 4}\nlaps: {warmup: 1, timed: 1}\n")
    vpbo = Path(sys.executable).with_name("vpbo")
    for k in range(kills):
        out = work / f"cli{k}"
        proc = subprocess.Popen([str(vpbo), "tune", "four_corners", "--workers", "2", "--iterations", "50",
                                 "--validate-laps", "0", "--config", str(cfg), "--out", str(out)],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        log = out / "evaluations.jsonl"
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not (log.exists() and log.read_bytes().count(b"\n") >= 1):
            time.sleep(0.05)
        family = descendants(proc.pid)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        time.sleep(3.0)
        alive = [p for p in family if Path(f"/proc/{p}").exists()]
        orphans += len(alive)
        for p in alive:
            os.kill(p, signal.SIGKILL)
    return kills, orphans


def _worker_kill(work: Path) -> dict[str, int]:
    import threading

    from test_fault_processes import _kill_one_worker_when_busy  # the test's killer thread

    from vpbo.tuning.executors import ProcessPool
    from vpbo.tuning.log import read_log

    pool = ProcessPool(2)
    done = threading.Event()
    holder: list = []
    warnings: list[str] = []
    killer = threading.Thread(target=_kill_one_worker_when_busy, args=(pool, holder, done), daemon=True)
    try:
        with make_study(work / "worker-kill", resume=False, seconds=0.5, on_warning=warnings.append) as study:
            holder.append(study)
            killer.start()
            study.run(10, pool, 2)
    finally:
        done.set()
        pool.shutdown(wait=True, cancel_futures=True)
    records = read_log(work / "worker-kill" / "evaluations.jsonl").records
    retried = sum("evaluating it again" in w for w in warnings)
    return {"evaluations": len(records), "unique": len({r.asked for r in records}),
            "failed": sum(r.failed for r in records), "retried": retried, "restarts": pool.restarts}


def _poison(work: Path) -> dict[str, int]:
    from vpbo.tuning.executors import ProcessPool

    pool = ProcessPool(2)
    try:
        with make_study(work / "poison", resume=False, seconds=0.1, poison_first=True,
                        on_warning=lambda m: None) as study:
            result = study.run(6, pool, 2)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    failed = [r for r in result.history if r.failed]
    return {"evaluations": len(result.history), "failed": len(failed),
            "reason": failed[0].reason.split(":")[0] if failed else "-"}


def _bomb() -> tuple[float, float]:
    from vpbo.errors import VpboError
    from vpbo.track import load_track

    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        load_track(BAD / "track_alias_bomb.yaml")
    except VpboError:
        pass
    elapsed = time.perf_counter() - t0
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return elapsed, peak / 1e6


def main() -> None:
    t_start = time.perf_counter()
    work = Path(tempfile.mkdtemp(prefix="vpbo-faults-"))
    os.environ["VPBO_CACHE_DIR"] = str(work / "cache-base")
    sections: list[str] = []

    print("bad inputs ...", flush=True)
    results = run_corpus(work / "corpus")
    cases = {c["name"]: c for c in load_cases()}
    outcomes = Counter(r.outcome for r in results)
    mismatched = [r for r in results if r.outcome == "error" and "expect" in cases[r.name]
                  and cases[r.name]["expect"] not in r.message]
    bomb_s, bomb_mb = _bomb()
    slowest = max(results, key=lambda r: r.seconds)
    sections.append(
        "## Bad inputs\n\n"
        f"The corpus of [`tests/data/bad/`](../tests/data/bad/cases.yaml) ({len(results)} cases: track, vehicle, "
        "tuning-config and params files, and command-line arguments and output paths) run through the command "
        "line, each in an empty working directory:\n\n"
        "| tried | one-line errors | accepted (documented) | tracebacks | hangs | overwrites | wrong message |\n"
        "|---:|---:|---:|---:|---:|---:|---:|\n"
        f"| {len(results)} | {outcomes['error']} | {outcomes['accepted']} | {outcomes['traceback']} | "
        f"{outcomes['hang']} | {outcomes['overwrite']} | {len(mismatched)} |\n\n"
        f"The slowest case took {slowest.seconds:.2f} s ({slowest.name}). The YAML alias bomb "
        f"(`track_alias_bomb.yaml`, {(BAD / 'track_alias_bomb.yaml').stat().st_size} bytes, nine levels) is "
        f"refused in {bomb_s * 1e3:.1f} ms with a peak of {bomb_mb:.2f} MB of Python allocations.\n"
        + "\nAccepted on purpose:\n"
        + "".join(f"\n- {r.name}: {cases[r.name]['accept']}" for r in results
                  if r.outcome == "accepted" and "accept" in cases[r.name])
        + "".join(f"\n- {r.outcome}: {r.name}: {r.message}" for r in results
                  if r.outcome != "error" and not (r.outcome == "accepted" and "accept" in cases[r.name]))
        + "".join(f"\n- wrong message: {r.name}: {r.message}" for r in mismatched) + "\n")

    print("defect tests ...", flush=True)
    defects = run_defect_tests(work, defect_test_files())
    sections.append(
        "## Defects found with bad inputs\n\n"
        "Each defect found by trying bad inputs has a test in a file of its area, "
        "`tests/faults/test_fault_<area>_inputs.py`:\n\n"
        "| file | tests | passed | failed | skipped |\n|---|---:|---:|---:|---:|\n"
        + "".join(f"| [`{name}`](../tests/faults/{name}) | {sum(c.values())} | {c['passed']} | {c['failed']} | "
                  f"{c['skipped']} |\n" for name, c in defects.items()) + "\n")

    print("files a command did not write ...", flush=True)
    house = run_refused(work / "house")
    refused = [r for r in house if r.outcome == "error" and "pass --force" in r.message]
    sections.append(
        "## Files a command did not write\n\n"
        f"{len(house)} commands run over files that vpbo did not write (`race --out`, `--plot`, `--report`; "
        "`raceline --csv` and the centerline CSV beside it, `--plot`; `tracks from-map --out`, `--plot`; "
        "`tracks generate --out`; `tracks export` in both layouts; `report`, `report --out`; `lap-log --out`; "
        "[`test_fault_house_outputs.py`](../tests/faults/test_fault_house_outputs.py)): "
        f"{len(refused)} refused with one line naming the file and `--force`, "
        f"{sum(r.outcome == 'overwrite' for r in house)} overwrites.\n"
        + "".join(f"\n- {r.outcome}: {r.name}: {r.message}" for r in house if r not in refused) + "\n")

    print("cache tampering ...", flush=True)
    template = build_template(work / "tamper-template")
    rows = []
    root = os.geteuid() == 0
    for i, (name, (_, needs_root)) in enumerate(tamper_cases().items()):
        if needs_root and not root:
            rows.append((name, "skipped (needs root)", ""))
            continue
        r = run_tamper_case(name, work / f"tamper{i:02d}", template)
        rows.append((name, r.outcome, r.detail))
    handled = sum(o in ("rebuilt", "refused") for _, o, _ in rows)
    tried = sum(not o.startswith("skipped") for _, o, _ in rows)
    sections.append(
        "## Solver cache\n\n"
        f"Tampering with a compiled entry, then loading it again: {handled} of {tried} cases refused or rebuilt, "
        f"{tried - handled} loaded.\n\n| case | outcome | detail |\n|---|---|---|\n"
        + "".join(f"| {n} | {o} | {d} |\n" for n, o, d in rows) + "\n")

    print("concurrent cold builds ...", flush=True)
    trials, failures, details = concurrent_cold_builds(work / "cold", COLD_TRIALS, processes=3)
    sections.append(
        "## Concurrent cold builds\n\n"
        f"{trials} trials of three processes released by one barrier, each building the MPCC solver into the "
        f"same empty cache: {failures} failures (an error, a fallback to the CasADi interface, or a failure "
        "marker left in the cache).\n" + "".join(f"\n- {d}" for d in details) + "\n")

    print("kill -9 of the main process ...", flush=True)
    counts = kill_main_series(work / "kills", kills=KILLS, iterations=4 * KILLS + 4, seed=20261215,
                              workers=2, seconds=0.4)
    print("kill -9 without the parent watch (control) ...", flush=True)
    os.environ["VPBO_FAULTS_NO_WATCH"] = "1"
    try:
        control = kill_main_series(work / "control", kills=3, iterations=16, seed=7, workers=2, seconds=0.4)
    finally:
        del os.environ["VPBO_FAULTS_NO_WATCH"]
    print("kill -9 of vpbo tune ...", flush=True)
    cli_kills, cli_orphans = _cli_kills(work / "cli", CLI_KILLS)
    print("worker faults ...", flush=True)
    wk = _worker_kill(work)
    poison = _poison(work)
    sections.append(
        "## Process faults\n\n"
        f"kill -9 of the tuning process at {counts.kills} seeded random moments of an {4 * KILLS + 4}-evaluation "
        "run on a pool of 2 workers, resuming after each (the evaluator sleeps 0.4 s instead of racing):\n\n"
        "| kills | lost | duplicated | corrupt | orphan processes | evaluations in the log |\n"
        "|---:|---:|---:|---:|---:|---:|\n"
        f"| {counts.kills} | {counts.lost} | {counts.duplicated} | {counts.corrupt} | {counts.orphans} | "
        f"{counts.evaluations} |\n\n"
        f"As a control, the same with the pool workers' parent watch switched off (`VPBO_FAULTS_NO_WATCH=1`, "
        f"the behaviour before it): {control.kills} kills left {control.orphans} orphan processes, "
        f"{control.orphans / max(1, control.kills):g} per kill (the forkserver, the resource tracker and the "
        "workers).\n\n"
        f"kill -9 of a real `vpbo tune four_corners --workers 2` after its first evaluation, {cli_kills} times: "
        f"{cli_orphans} processes (workers, forkserver, resource tracker) still running 3 s later.\n\n"
        f"One pool worker killed mid-evaluation in a 10-evaluation run: {wk['evaluations']} evaluations logged, "
        f"{wk['unique']} distinct, {wk['failed']} failed, {wk['retried']} evaluated again, "
        f"{wk['restarts']} pool restart. A point that kills its worker every time: {poison['evaluations']} "
        f"evaluations logged, {poison['failed']} failed with the reason '{poison['reason']}', the run finished.\n")

    if dask():
        print("dask ...", flush=True)
        run = run_dask_kill(work / "dask", iterations=20)
        sections.append(
            "## Dask\n\n"
            "A 20-evaluation `vpbo tune --scheduler` on a `dask scheduler` and two `dask worker --no-nanny` "
            "processes on 127.0.0.1, one worker killed with SIGKILL mid-run: "
            f"{'exit status 0' if run.result.outcome == 'accepted' else run.result.outcome}, "
            f"{run.evaluations} evaluations logged, {run.lost} lost, "
            f"{run.duplicated} duplicated, {run.workers} workers seen in the log.\n")

    elapsed = time.perf_counter() - t_start
    head = (
        "# Reliability\n\n"
        "What the fault suite of [`tests/faults/`](../tests/faults/) measures, at full size. Regenerate this "
        "page with\n\n```bash\npython tests/faults/report.py\n```\n\n"
        "(the tests run the same cases at a smaller size in CI). Measured on "
        f"{platform.system()} {platform.machine()}, Python {platform.python_version()}, "
        f"{os.cpu_count()} cores, as {'root' if os.geteuid() == 0 else 'a normal user'}, in {elapsed / 60:.1f} "
        "minutes.\n\n"
        "Targets: 0 lost, 0 duplicated, 0 corrupt and 0 orphan processes after 20 kills; every bad input a "
        "one-line error (or an accepted input documented here) with 0 tracebacks, 0 hangs and 0 overwrites; "
        "every tampered cache entry refused or rebuilt; 0 failures in 50 concurrent cold builds; every command "
        "refuses, in one line, to replace a file it did not write.\n\n")
    DOC.write_text(head + "\n".join(sections), encoding="utf-8")
    print(f"wrote {DOC} in {elapsed:.0f} s")


if __name__ == "__main__":
    main()
