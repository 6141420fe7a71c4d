"""The solver cache refuses what it cannot trust, and concurrent cold builds never fail."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest
from cache_cases import build_template, concurrent_cold_builds, run_tamper_case, tamper_cases

from vpbo.errors import CompileError
from vpbo.planner import codegen

pytestmark = pytest.mark.codegen

ROOT = hasattr(os, "geteuid") and os.geteuid() == 0


@pytest.fixture(scope="module")
def template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_template(tmp_path_factory.mktemp("cache-template"))


@pytest.mark.parametrize("name", list(tamper_cases()))
def test_tampered_entry_is_rebuilt_never_loaded(name: str, tmp_path: Path, template: Path) -> None:
    if tamper_cases()[name][1] and not ROOT:
        pytest.skip("changing a file's owner needs root")
    result = run_tamper_case(name, tmp_path, template)
    assert result.outcome == "rebuilt", result


def test_cache_creates_its_own_directory_and_leaves_a_shared_one_alone(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    shared = tmp_path / "shared"
    shared.mkdir()
    os.chmod(shared, 0o1777)
    monkeypatch.setenv("VPBO_CACHE_DIR", str(shared))
    assert codegen.cache_dir() == shared / "vpbo"
    funcs = codegen.load_stage_functions("mpcc", True)
    assert funcs.path is not None and funcs.path.is_relative_to(shared / "vpbo")
    assert stat.S_IMODE(os.stat(shared).st_mode) == 0o1777
    assert stat.S_IMODE(os.stat(shared / "vpbo").st_mode) == 0o700
    key = shared / "vpbo" / codegen.KEY_FILE
    assert stat.S_IMODE(os.stat(key).st_mode) == 0o600 and len(key.read_bytes()) == 32


@pytest.mark.parametrize("damage", ["world-writable", "symlink", "other owner"])
def test_untrusted_cache_directory_is_one_clear_error(damage: str, tmp_path: Path) -> None:
    root = tmp_path / "cache"
    if damage == "world-writable":
        root.mkdir()
        os.chmod(root, 0o777)
        expect = "writable by group or others"
    elif damage == "symlink":
        (tmp_path / "elsewhere").mkdir(mode=0o700)
        os.symlink(tmp_path / "elsewhere", root)
        expect = "symbolic link"
    else:
        if not ROOT:
            pytest.skip("changing a directory's owner needs root")
        root.mkdir(mode=0o700)
        os.chown(root, 65534, 65534)
        expect = "owned by uid 65534"
    with pytest.raises(CompileError, match=expect) as info:
        codegen.load_stage_functions("mpcc", True, root=root)
    assert "VPBO_CACHE_DIR" in str(info.value) and "\n" not in str(info.value)
    assert not (tmp_path / "elsewhere" / codegen.KEY_FILE).exists()


def test_concurrent_cold_builds_never_fail(tmp_path: Path) -> None:
    """Three processes released together build one solver into an empty cache, 6 times: all get the direct QP."""
    trials, failures, details = concurrent_cold_builds(tmp_path, trials=6, processes=3)
    assert trials == 6 and failures == 0, details


def test_concurrent_cold_builds_compile_once(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Three processes released together into an empty cache, twice: each time the planner library is
    compiled once, by one of them; the other two wait for its entry and load it (the compiler is
    wrapped to count the compiles that write a library)."""
    real = codegen.find_compiler()
    if real is None:
        pytest.skip("no C compiler")
    log = tmp_path / "compiles.log"
    wrapper = tmp_path / "counting-cc"
    wrapper.write_text(f'#!/bin/sh\ncase " $* " in *" -o "*) echo "$$" >> "{log}";; esac\nexec "{real}" "$@"\n')
    wrapper.chmod(0o755)
    monkeypatch.setenv("CC", str(wrapper))
    trials, failures, details = concurrent_cold_builds(tmp_path, trials=2, processes=3)
    assert trials == 2 and failures == 0, details
    assert len(log.read_text().splitlines()) == 2, log.read_text()
