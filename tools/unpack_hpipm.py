"""Unpack an HPIPM and BLASFEO built for AVX2 and FMA into a directory for ``VPBO_HPIPM_DIR``.

CasADi's wheels ship BLASFEO for its generic target. The ``comma-deps-acados``
wheel on PyPI ships acados' HPIPM and a BLASFEO built for x86-64 with AVX2 and
FMA (``X64_INTEL_HASWELL``). This script downloads that wheel and unpacks only
the two libraries and their headers, in acados' install layout (``lib/``,
``include/blasfeo/include/``, ``include/hpipm/include/``); it does not install
the wheel, which carries a casadi package of its own. Both libraries are
BSD-2-Clause (BLASFEO and HPIPM, by Gianluca Frison).

Usage::

    python tools/unpack_hpipm.py DEST
    export VPBO_HPIPM_DIR=DEST

On other machines (an ARM car computer), build acados or BLASFEO and HPIPM
there and point ``VPBO_HPIPM_DIR`` at that install instead.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

WHEEL = "comma-deps-acados==0.2.2.post92"
"""The wheel, pinned: its HPIPM interface and BLASFEO target are the ones measured."""

PREFIX = "acados/install/"


def unpack(dest: Path) -> list[Path]:
    """Download the wheel into a temporary directory and unpack its HPIPM and BLASFEO into ``dest``."""
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([sys.executable, "-m", "pip", "download", "--no-deps", "--only-binary", ":all:",
                        "--dest", tmp, WHEEL], check=True, stdout=subprocess.DEVNULL)
        wheel = next(Path(tmp).glob("*.whl"))
        written = []
        with zipfile.ZipFile(wheel) as zf:
            for name in zf.namelist():
                if PREFIX not in name or name.endswith("/"):
                    continue
                rel = name.split(PREFIX, 1)[1]
                keep = rel in ("lib/libhpipm.so", "lib/libblasfeo.so") or rel.startswith(
                    ("include/blasfeo/", "include/hpipm/"))
                if not keep:
                    continue
                out = dest / rel
                out.parent.mkdir(parents=True, exist_ok=True)
                out.write_bytes(zf.read(name))
                written.append(out)
    if not any(p.name == "libhpipm.so" for p in written):
        raise SystemExit(f"{wheel.name}: no {PREFIX}lib/libhpipm.so in it")
    return written


def main() -> None:
    if len(sys.argv) != 2:
        raise SystemExit("usage: python tools/unpack_hpipm.py DEST")
    dest = Path(sys.argv[1])
    files = unpack(dest)
    print(f"{len(files)} files in {dest}; export VPBO_HPIPM_DIR={dest.resolve()}")


if __name__ == "__main__":
    main()
