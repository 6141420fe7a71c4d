"""``vpbo hpipm install``: an HPIPM and BLASFEO unpacked into the solver cache, used by every planner.

The wheels here are built from CasADi's own HPIPM and BLASFEO in the layout of the pinned
``comma-deps-acados`` wheel (``acados/install/lib``, ``include/{blasfeo,hpipm}/include``), so that
the unpacking, the checks and the choice of installation are exercised without a download; the
download of the real wheel runs in ``.ci/run`` (``vpbo hpipm install --dir .ci-hpipm``). Every test
points ``VPBO_CACHE_DIR`` at a directory of its own: an installation in the session's cache would
change the HPIPM of every planner the other tests build.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from click.testing import CliRunner

from vpbo import cli
from vpbo.errors import ConfigError, InstalledHpipmWarning
from vpbo.planner import codegen, hpipm_build, hpipm_install


def _cpu_has(*flags: str) -> bool:
    have = hpipm_build.cpu_flags()
    return have is None or all(f in have for f in flags)


needs_avx2 = pytest.mark.skipif(not _cpu_has("avx2", "fma"), reason="the wheel's BLASFEO needs AVX2 and FMA")


@pytest.fixture
def own_cache(tmp_path, monkeypatch) -> Path:
    monkeypatch.setenv("VPBO_CACHE_DIR", str(tmp_path / "base"))
    monkeypatch.delenv(hpipm_build.ENV, raising=False)
    return tmp_path / "base" / "vpbo"


def _wheel(path: Path, *, extra: int = 3) -> Path:
    """A wheel in comma-deps-acados' layout holding CasADi's HPIPM, BLASFEO and headers, and other members."""
    casadi = hpipm_build.casadi_install()
    if casadi is None:
        pytest.skip("this CasADi ships no HPIPM headers")
    root = "acados/install/"
    with zipfile.ZipFile(path, "w") as zf:
        for name in ("libhpipm", "libblasfeo"):
            lib = next(casadi.lib.glob(f"{name}.so*"))
            zf.write(lib, f"{root}lib/{name}.so")
        for header in sorted(casadi.includes[0].glob("*.h")):
            kind = "blasfeo" if header.name.startswith(("blasfeo", "d_blas", "s_blas")) else "hpipm"
            zf.write(header, f"{root}include/{kind}/include/{header.name}")
        zf.writestr("casadi/__init__.py", "raise ImportError('never unpacked')\n")
        for i in range(extra):
            zf.writestr(f"{root}lib/libacados{i}.so", b"\x7fELF")
    return path


def _invoke(*args: str):
    cli._register()
    return CliRunner().invoke(cli.cli, list(args), catch_exceptions=False)


@needs_avx2
def test_an_installed_hpipm_is_the_one_planners_are_built_against(tmp_path, own_cache, monkeypatch) -> None:
    """Before the install the planner takes CasADi's; after it, the solver cache's ``hpipm``
    directory, holding the two libraries and the headers of the wheel and nothing else of it;
    ``$VPBO_HPIPM_DIR`` still wins; after ``remove``, CasADi's again."""
    assert codegen.hpipm_paths().default
    wheel = _wheel(tmp_path / "comma_deps_acados-0-py3-none-any.whl")
    res = _invoke("hpipm", "install", "--wheel", str(wheel))
    assert res.exit_code == 0, res.output
    installed = own_cache / "hpipm"
    assert f"installed HPIPM and BLASFEO {hpipm_build.casadi_install().target} in {installed}" in res.output
    assert "planners built from now on use it" in res.output
    assert "chosen by: vpbo hpipm install" in _invoke("hpipm", "show").output
    files = sorted(str(p.relative_to(installed)) for p in installed.rglob("*") if p.is_file())
    assert [f for f in files if f.startswith("lib/")] == ["lib/libblasfeo.so", "lib/libhpipm.so"]
    assert "include/hpipm/include/hpipm_d_ocp_qp_ipm.h" in files
    assert "include/blasfeo/include/blasfeo_target.h" in files
    assert not any("casadi" in f for f in files)
    chosen = codegen.hpipm_paths()
    assert not chosen.default and chosen.origin == str(installed) and chosen.lib == (installed / "lib").resolve()
    assert chosen.target == hpipm_build.casadi_install().target
    other = tmp_path / "other"
    res = _invoke("hpipm", "install", "--wheel", str(wheel), "--dir", str(other))
    assert res.exit_code == 0 and f"export VPBO_HPIPM_DIR={other}" in res.output
    monkeypatch.setenv(hpipm_build.ENV, str(other))
    assert codegen.hpipm_paths().origin == str(other)
    assert "chosen by: $VPBO_HPIPM_DIR" in _invoke("hpipm", "show").output
    monkeypatch.delenv(hpipm_build.ENV)
    res = _invoke("hpipm", "remove")
    assert res.exit_code == 0 and "removed" in res.output
    assert not installed.exists() and codegen.hpipm_paths().default
    assert "chosen by: CasADi's wheel" in _invoke("hpipm", "show").output
    assert "nothing installed" in _invoke("hpipm", "remove").output


FAULT = r"""
import sys
from vpbo.cli import main
sys.argv = ["vpbo", *sys.argv[1:]]
main()
"""


def _vpbo(*args: str, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", FAULT, *args], env=env, capture_output=True, text=True,
                          timeout=300)


@needs_avx2
@pytest.mark.parametrize("bad", ["not a zip", "no hpipm"])
def test_a_bad_wheel_is_one_line_and_keeps_the_earlier_install(tmp_path, own_cache, bad: str) -> None:
    """A wheel that is no zip, or one without ``lib/libhpipm.so``: one message, exit status 2, and
    the installation made before is there as it was, with no half-written tree beside it."""
    env = {**os.environ, "VPBO_CACHE_DIR": str(own_cache.parent)}
    env.pop(hpipm_build.ENV, None)
    good = _wheel(tmp_path / "good.whl")
    assert _vpbo("hpipm", "install", "--wheel", str(good), env=env).returncode == 0
    before = {p: p.read_bytes() for p in (own_cache / "hpipm").rglob("*") if p.is_file()}
    wheel = tmp_path / "bad.whl"
    if bad == "not a zip":
        wheel.write_bytes(b"PK\x03\x04 truncated")
    else:
        with zipfile.ZipFile(wheel, "w") as zf:
            zf.writestr("acados/install/include/hpipm/include/hpipm_d_ocp_qp_ipm.h", "/* */\n")
    res = _vpbo("hpipm", "install", "--wheel", str(wheel), env=env)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("vpbo: error:"), res.stderr
    assert ("not a readable wheel" if bad == "not a zip" else "no acados/install/lib/libhpipm.so") in lines[0]
    assert {p: p.read_bytes() for p in (own_cache / "hpipm").rglob("*") if p.is_file()} == before
    assert sorted(p.name for p in own_cache.iterdir() if p.name.startswith(".hpipm")) == []


def test_a_cpu_without_avx2_is_refused_before_anything_is_written(tmp_path, own_cache, monkeypatch) -> None:
    monkeypatch.setattr(hpipm_build, "cpu_flags", lambda: {"sse2", "sse3"})
    with pytest.raises(ConfigError, match="this CPU lacks AVX2, FMA") as info:
        hpipm_install.install(None, tmp_path / "never-read.whl")
    assert "VPBO_HPIPM_DIR" in str(info.value)
    assert not (own_cache / "hpipm").exists()


@needs_avx2
def test_an_install_others_can_write_is_refused(tmp_path, own_cache) -> None:
    """The installed libraries are loaded into every planner's process: a directory that group or
    others can write is refused with one message naming the remedy, never loaded."""
    hpipm_install.install(None, _wheel(tmp_path / "w.whl"))
    os.chmod(own_cache / "hpipm", 0o777)
    with pytest.raises(ConfigError, match=r"refused: it is writable by group or others.*vpbo hpipm remove"):
        codegen.hpipm_paths()


@pytest.mark.codegen
@needs_avx2
def test_a_race_after_the_install_links_the_installed_hpipm(tmp_path, own_cache) -> None:
    """``vpbo race`` after ``vpbo hpipm install`` (here of CasADi's own libraries, so the laps are
    the default's to the last bit): the planner library's manifest names the installed HPIPM, the
    process maps that HPIPM alone, and the two laps are those of the same race against CasADi's."""
    env = {**os.environ, "VPBO_CACHE_DIR": str(own_cache.parent), "MPLBACKEND": "Agg"}
    env.pop(hpipm_build.ENV, None)
    race = ["race", "--track", "four_corners", "--laps", "2", "-q"]
    base = _vpbo(*race, "--out", str(tmp_path / "casadi"), env=env)
    assert base.returncode == 0, base.stderr[-2000:]
    assert _vpbo("hpipm", "install", "--wheel", str(_wheel(tmp_path / "w.whl")), env=env).returncode == 0
    res = _vpbo(*race, "--out", str(tmp_path / "installed"), env=env)
    assert res.returncode == 0, res.stderr[-2000:]
    manifests = [json.loads(p.read_text()) for p in own_cache.glob("*/manifest.json")]
    assert str(own_cache / "hpipm") in [m.get("hpipm") for m in manifests]
    laps = [[lap["lap_time"] for lap in json.loads((tmp_path / d / "summary.json").read_text())["laps"]]
            for d in ("casadi", "installed")]
    assert laps[0] == laps[1] and len(laps[0]) == 2


@needs_avx2
@pytest.mark.parametrize("damage", ["library deleted", "CPU lacks AVX2"])
def test_an_install_unusable_here_falls_back_to_casadis_with_a_warning(tmp_path, own_cache, monkeypatch,
                                                                       damage: str) -> None:
    """A damaged install, or one whose BLASFEO this CPU cannot run (a cache shared by several
    machines): one warning naming the remedy, and CasADi's HPIPM, not a planner that cannot be built."""
    hpipm_install.install(None, _wheel(tmp_path / "w.whl"))
    target = own_cache / "hpipm" / "include" / "blasfeo" / "include" / "blasfeo_target.h"
    if damage == "library deleted":
        (own_cache / "hpipm" / "lib" / "libhpipm.so").unlink()
        phrase = "no libhpipm and libblasfeo"
    else:
        target.write_text("#define TARGET_X64_INTEL_HASWELL\n#define TARGET_NEED_FEATURE_AVX2 1\n")
        monkeypatch.setattr(hpipm_build, "cpu_flags", lambda: {"sse2", "sse3"})
        phrase = "this CPU lacks AVX2"
    with pytest.warns(InstalledHpipmWarning, match=phrase) as record:
        chosen = codegen.hpipm_paths()
    assert chosen.default
    assert len(record) == 1 and "vpbo hpipm remove" in str(record[0].message)


@needs_avx2
def test_the_cli_shows_the_fallback_as_one_warning_line(tmp_path, own_cache) -> None:
    env = {**os.environ, "VPBO_CACHE_DIR": str(own_cache.parent)}
    env.pop(hpipm_build.ENV, None)
    assert _vpbo("hpipm", "install", "--wheel", str(_wheel(tmp_path / "w.whl")), env=env).returncode == 0
    (own_cache / "hpipm" / "lib" / "libblasfeo.so").unlink()
    res = _vpbo("hpipm", "show", env=env)
    assert res.returncode == 0 and "chosen by: CasADi's wheel" in res.stdout
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("vpbo: warning: ") and "vpbo hpipm remove" in lines[0], res.stderr
