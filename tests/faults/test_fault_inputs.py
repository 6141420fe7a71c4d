"""The bad-input corpus of ``tests/data/bad/``: every case a one-line error, no traceback, hang or overwrite."""

from __future__ import annotations

import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import pytest
from corpus import BOMB, cases, write_corpus
from harness import BAD, load_cases, run_case

from vpbo._config import MAX_INPUT_BYTES, read_yaml
from vpbo.errors import MAX_MESSAGE, ConfigError, TrackError, VpboError, show
from vpbo.track import load_track

CASES = load_cases()


def test_corpus_files_are_current(tmp_path: Path) -> None:
    """``cases.yaml`` and the data files are what ``python tests/faults/corpus.py`` writes."""
    n = write_corpus(tmp_path)
    assert n == len(CASES) == len(cases()) >= 120
    for p in sorted(tmp_path.iterdir()):
        assert (BAD / p.name).read_bytes() == p.read_bytes(), p.name


@pytest.mark.parametrize("case", CASES, ids=[c["name"] for c in CASES])
def test_bad_input_is_one_line_error(case: dict, tmp_path: Path) -> None:
    result = run_case(case, tmp_path)
    if "accept" in case:
        assert result.outcome == "accepted", result
        return
    assert result.outcome == "error", result
    assert case["expect"] in result.message, result.message
    assert len(result.message) <= MAX_MESSAGE + len("vpbo: error: ")
    assert result.seconds < 10.0


@pytest.mark.parametrize("path", ["track_alias_bomb.yaml", "config_alias_bomb.yaml"])
def test_alias_bomb_refused_fast_and_small(path: str) -> None:
    """The 9-level "billion laughs" (under 600 bytes) is refused in < 2 s and < 100 MB."""
    file = BAD / path
    assert file.stat().st_size < 600 and file.read_text() == BOMB
    tracemalloc.start()
    t0 = time.perf_counter()
    with pytest.raises(VpboError, match=r"YAML aliases \(\*name\) are not accepted") as info:
        load_track(file) if path.startswith("track") else read_yaml(file)
    elapsed = time.perf_counter() - t0
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert elapsed < 2.0 and peak < 100e6
    assert "line 2" in str(info.value)


def test_alias_bomb_on_the_command_line() -> None:
    """``vpbo tracks info`` on the bomb, as a process: one line, status 2, < 100 MiB above a good track's RSS."""
    code = ("import resource, sys\n"
            "from vpbo.cli import main\n"
            "sys.argv = ['vpbo', 'tracks', 'info', sys.argv[1]]\n"
            "try:\n    main()\n"
            "finally:\n    print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stdout)\n")
    good = subprocess.run([sys.executable, "-c", code, "oval"], capture_output=True, text=True, timeout=60)
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-c", code, str(BAD / "track_alias_bomb.yaml")],
                         capture_output=True, text=True, timeout=60)
    assert time.perf_counter() - t0 < 30
    assert good.returncode == 0 and res.returncode == 2
    assert res.stderr.count("\n") == 1 and "YAML aliases" in res.stderr
    baseline = int(good.stdout.strip().splitlines()[-1])
    assert int(res.stdout.strip()) < baseline + 100 * 1024  # ru_maxrss [KiB] on Linux


def test_messages_quote_values_briefly() -> None:
    import numpy as np

    assert show(np.float64(-0.5)) == "-0.5"
    assert show(np.int64(3)) == "3"
    assert show("x" * 1000).endswith("...") and len(show("x" * 1000)) == 80
    nested = [[list(range(10**4))] * 10**3] * 10**3  # 10^10 numbers if rendered in full
    t0 = time.perf_counter()
    assert len(show(nested)) == 80
    assert time.perf_counter() - t0 < 0.1
    assert len(str(ConfigError("y" * 10**6))) == MAX_MESSAGE


def test_duplicate_yaml_keys_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "dup.yaml"
    path.write_text("mass: 3.5\nnested: {a: 1, a: 2}\n")
    with pytest.raises(ConfigError, match=r"dup.yaml: not valid YAML at line 2 \(key 'a' appears twice"):
        read_yaml(path)


def test_input_larger_than_the_cap_is_refused_unread(tmp_path: Path) -> None:
    path = tmp_path / "big.yaml"
    with open(path, "wb") as fh:
        fh.truncate(MAX_INPUT_BYTES + 1)
    with pytest.raises(TrackError, match="larger than 16 MiB"):
        load_track(path)


def test_track_name_cannot_leave_the_working_directory(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A track named ``../x`` is refused before it becomes ``tune``'s default ``--out``."""
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    result = run_case({"name": "traversal", "argv": ["tune", "{bad}/track_name_traversal.yaml",
                                                     "--iterations", "1", "--validate-laps", "0"]}, work)
    assert result.outcome == "error" and "becomes part of file names" in result.message
    assert sorted(p.name for p in tmp_path.iterdir()) == ["work"] and not any(work.iterdir())
