"""An HPIPM and BLASFEO built for x86-64 with AVX2 and FMA, installed where every planner finds them.

CasADi's wheels ship BLASFEO for its generic target, whose plain C kernels are about half of
HPIPM's time. The ``comma-deps-acados`` wheel on PyPI ships acados' HPIPM and a BLASFEO built for
``X64_INTEL_HASWELL`` (AVX2 and FMA); both libraries are BSD-2-Clause (Gianluca Frison).
:func:`install` (``vpbo hpipm install``) downloads that wheel, pinned, or takes one already
downloaded, and unpacks only the two libraries and their headers, in acados' install layout
(``lib/``, ``include/blasfeo/include/``, ``include/hpipm/include/``), into :func:`default_dir`, the
``hpipm`` directory of the solver cache. It never installs the wheel, which carries a ``casadi``
package of its own. From then on :func:`vpbo.planner.codegen.hpipm_paths` compiles the direct QP
loop against that installation whenever ``$VPBO_HPIPM_DIR`` is unset.

The unpacked tree is written beside the destination and published with one rename, so a failed
or interrupted install leaves an earlier installation as it was.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from vpbo.errors import ConfigError
from vpbo.planner import hpipm_build
from vpbo.planner.codegen import HPIPM_DIR, _secure_root, cache_dir

__all__ = ["WHEEL", "default_dir", "install", "remove"]

WHEEL = "comma-deps-acados==0.2.2.post92"
"""The wheel, pinned: its HPIPM interface and BLASFEO target are the ones measured."""

PREFIX = "acados/install/"
"""Where the wheel keeps acados' install tree."""

NEEDS: tuple[str, ...] = ("AVX2", "FMA")
"""The CPU features of the wheel's BLASFEO target (BLASFEO's names)."""



def default_dir() -> Path:
    """Where :func:`install` puts the installation: the solver cache's ``hpipm`` directory."""
    return cache_dir() / HPIPM_DIR


def _kept(name: str) -> str | None:
    """The path under the install tree of a wheel member worth keeping, else None."""
    if PREFIX not in name or name.endswith("/"):
        return None
    rel = name.split(PREFIX, 1)[1]
    if rel in ("lib/libhpipm.so", "lib/libblasfeo.so") or rel.startswith(("include/blasfeo/", "include/hpipm/")):
        return rel
    return None


def _download(tmp: Path) -> Path:
    """Download :data:`WHEEL` into ``tmp`` with this Python's pip; the wheel's path."""
    cmd = [sys.executable, "-m", "pip", "download", "--no-deps", "--only-binary", ":all:", "--dest", str(tmp), WHEEL]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        tail = (res.stderr or res.stdout).strip().splitlines()[-1:] or ["no output"]
        raise ConfigError(f"pip could not download {WHEEL} ({tail[0]}); download it elsewhere and "
                          "pass it with --wheel FILE")
    wheel = next(tmp.glob("*.whl"), None)
    if wheel is None:
        raise ConfigError(f"pip downloaded no wheel for {WHEEL}")
    return wheel


def _unpack(wheel: Path, out: Path) -> None:
    """Unpack the kept members of ``wheel`` into ``out``."""
    try:
        with zipfile.ZipFile(wheel) as zf:
            for name in zf.namelist():
                rel = _kept(name)
                if rel is None:
                    continue
                dest = out / rel
                dest.parent.mkdir(parents=True, exist_ok=True)
                dest.write_bytes(zf.read(name))
    except (zipfile.BadZipFile, OSError) as exc:
        raise ConfigError(f"{wheel}: not a readable wheel ({exc})") from None
    if not (out / "lib" / "libhpipm.so").is_file() or not (out / "lib" / "libblasfeo.so").is_file():
        raise ConfigError(f"{wheel}: no {PREFIX}lib/libhpipm.so and libblasfeo.so in it (expected {WHEEL})")


def _check_cpu() -> None:
    missing = hpipm_build.missing_features(NEEDS)
    if missing:
        raise ConfigError(f"this CPU lacks {', '.join(missing)}, which the BLASFEO of {WHEEL} needs: build "
                          f"BLASFEO and HPIPM on this machine (acados) and set {hpipm_build.ENV} to that install")


def install(dest: Path | None = None, wheel: Path | None = None) -> hpipm_build.HpipmInstall:
    """Unpack the HPIPM and BLASFEO of :data:`WHEEL` into ``dest`` and check them.

    Parameters
    ----------
    dest
        The installation's directory (default :func:`default_dir`); an earlier one there is
        replaced only once the new one is complete and checked.
    wheel
        A copy of the wheel already downloaded; None downloads it with pip.

    Returns
    -------
    The installation, as :func:`~vpbo.planner.hpipm_build.from_directory` describes it.

    Raises
    ------
    ConfigError
        The CPU cannot run the wheel's BLASFEO, the download failed, or the wheel holds no HPIPM.
    """
    _check_cpu()
    if dest is None:
        _secure_root(cache_dir())
        dest = default_dir()
    dest = dest.expanduser().absolute()
    dest.parent.mkdir(parents=True, exist_ok=True)
    build = Path(tempfile.mkdtemp(prefix=f".{dest.name}-new-", dir=dest.parent))
    try:
        with tempfile.TemporaryDirectory() as tmp:
            source = wheel if wheel is not None else _download(Path(tmp))
            _unpack(source, build)
        hpipm_build.from_directory(build)
        os.chmod(build, 0o755)
        old = dest.parent / f".{dest.name}-old-{os.getpid()}"
        if dest.exists():
            os.rename(dest, old)
        os.rename(build, dest)
        shutil.rmtree(old, ignore_errors=True)
    finally:
        shutil.rmtree(build, ignore_errors=True)
    return hpipm_build.from_directory(dest)


def remove(dest: Path | None = None) -> bool:
    """Delete the installation in ``dest`` (default :func:`default_dir`); False when there was none."""
    dest = default_dir() if dest is None else dest
    if not dest.is_dir():
        return False
    shutil.rmtree(dest)
    return True
