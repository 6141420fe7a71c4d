"""Cache tampering and concurrent cold builds, shared by the tests and ``docs/reliability.md``.

Each tampering case builds a valid entry of the MPCC stage functions in a
fresh cache, damages it in one way, and loads again: the outcome is
``rebuilt`` (the entry was refused and compiled anew, the planted library's
constructor never ran), ``refused`` (a one-line :class:`CompileError`) or
``loaded`` (the damage went unnoticed: a failure).
"""

from __future__ import annotations

import json
import multiprocessing
import os
import shutil
import stat
import subprocess
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from vpbo.errors import CompileError
from vpbo.planner import codegen

PLANT_C = r"""
#include <stdio.h>
#include <stdlib.h>
__attribute__((constructor)) static void planted(void) {
    const char *path = getenv("VPBO_PLANTED_MARK");
    if (path) { FILE *f = fopen(path, "w"); if (f) { fputs("ran\n", f); fclose(f); } }
}
"""

NOBODY = 65534


@dataclass(frozen=True)
class TamperResult:
    """One tampering case: its name, the outcome and a detail."""

    name: str
    outcome: str
    detail: str


def _entry(root: Path) -> Path:
    funcs = codegen.load_stage_functions("mpcc", True, root=root)
    assert funcs.path is not None and funcs.compile_time > 0
    return funcs.path.parent


def _plant(entry: Path, workdir: Path, fix_checksum: bool) -> None:
    """Replace the entry's library by one whose constructor writes ``$VPBO_PLANTED_MARK``."""
    src = workdir / "plant.c"
    src.write_text(PLANT_C)
    lib = entry / codegen.LIBRARY
    subprocess.run([codegen.find_compiler() or "cc", "-shared", "-fPIC", str(src), "-o", str(lib)], check=True)
    os.chmod(lib, 0o700)
    if fix_checksum:
        manifest = json.loads((entry / codegen.MANIFEST).read_text())
        digest = codegen._sha256(lib)
        manifest.update(sha256=digest, hmac=digest)
        (entry / codegen.MANIFEST).write_text(json.dumps(manifest))


def _other_owner(path: Path) -> None:
    os.chown(path, NOBODY, NOBODY, follow_symlinks=False)


def _symlinked_entry(entry: Path, workdir: Path) -> None:
    outside = workdir / "outside"
    shutil.copytree(entry, outside)
    shutil.rmtree(entry)
    os.symlink(outside, entry)


def _symlinked_library(entry: Path, workdir: Path) -> None:
    outside = workdir / "outside.so"
    shutil.copy2(entry / codegen.LIBRARY, outside)
    (entry / codegen.LIBRARY).unlink()
    os.symlink(outside, entry / codegen.LIBRARY)


def tamper_cases() -> dict[str, tuple[Callable[[Path, Path], None], bool]]:
    """name -> (damage(entry, workdir), needs root)."""
    return {
        "library appended to": (lambda e, w: open(e / codegen.LIBRARY, "ab").write(b"tampered"), False),
        "library planted, manifest checksum left": (lambda e, w: _plant(e, w, False), False),
        "library planted, manifest checksum updated": (lambda e, w: _plant(e, w, True), False),
        "manifest deleted": (lambda e, w: (e / codegen.MANIFEST).unlink(), False),
        "manifest not JSON": (lambda e, w: (e / codegen.MANIFEST).write_text("{"), False),
        "manifest of another key": (
            lambda e, w: (e / codegen.MANIFEST).write_text(
                (e / codegen.MANIFEST).read_text().replace(e.name, "0" * 24)), False),
        "library deleted": (lambda e, w: (e / codegen.LIBRARY).unlink(), False),
        "entry world-writable": (lambda e, w: os.chmod(e, 0o777), False),
        "library group-writable": (lambda e, w: os.chmod(e / codegen.LIBRARY, 0o720), False),
        "manifest world-writable": (lambda e, w: os.chmod(e / codegen.MANIFEST, 0o666), False),
        "entry a symlink out of the cache": (_symlinked_entry, False),
        "library a symlink out of the cache": (_symlinked_library, False),
        "entry replaced by a file": (lambda e, w: (shutil.rmtree(e), e.write_text("x")), False),
        "entry owned by another user": (lambda e, w: _other_owner(e), True),
        "library owned by another user": (lambda e, w: _other_owner(e / codegen.LIBRARY), True),
        "checksum key deleted": (lambda e, w: (e.parent / codegen.KEY_FILE).unlink(), False),
    }


def build_template(workdir: Path) -> Path:
    """A cache holding one freshly compiled entry, to copy for each case."""
    root = workdir / "template"
    _entry(root)
    return root


def run_tamper_case(name: str, workdir: Path, template: Path | None = None) -> TamperResult:
    """Build (or copy ``template``), damage as ``name`` says, load again; how the cache answered."""
    damage, _ = tamper_cases()[name]
    root = workdir / "cache"
    if template is None:
        entry = _entry(root)
    else:
        shutil.copytree(template, root)
        (entry,) = [p for p in root.iterdir() if p.is_dir()]
    mark = workdir / "planted-ran"
    os.environ["VPBO_PLANTED_MARK"] = str(mark)
    try:
        damage(entry, workdir)
        try:
            funcs = codegen.load_stage_functions("mpcc", True, root=root)
        except CompileError as exc:
            return TamperResult(name, "refused", str(exc).splitlines()[0][:200])
    finally:
        os.environ.pop("VPBO_PLANTED_MARK", None)
    if mark.exists():
        return TamperResult(name, "loaded", "the planted library's constructor ran")
    st = os.lstat(entry)
    fresh = (funcs.compile_time > 0 and stat.S_ISDIR(st.st_mode) and st.st_uid == os.geteuid()
             and codegen.entry_problem(entry, codegen.generate("mpcc", True, codegen.find_compiler() or "cc"),
                                       codegen._checksum_key(root)) is None)
    if fresh:
        return TamperResult(name, "rebuilt", f"compiled again in {funcs.compile_time:.2f} s")
    if name == "checksum key deleted" and funcs.compile_time > 0:
        return TamperResult(name, "rebuilt", "new key; entry compiled again")
    return TamperResult(name, "loaded", f"compile time {funcs.compile_time:.2f} s")


def _cold_build(root: str, barrier: object, queue: object) -> None:
    try:
        barrier.wait(30)  # type: ignore[attr-defined]
        funcs = codegen.load_stage_functions("mpcc", True, root=Path(root))
        queue.put(("ok" if funcs.direct_qp and funcs.compiled else "fallback", ""))  # type: ignore[attr-defined]
    except BaseException as exc:  # the failure is the measurement
        queue.put(("error", f"{type(exc).__name__}: {exc}"))  # type: ignore[attr-defined]


def concurrent_cold_builds(workdir: Path, trials: int, processes: int = 3) -> tuple[int, int, list[str]]:
    """``trials`` times: ``processes`` forked processes released by one barrier build into one empty cache.

    Returns
    -------
    (trials, failures, details): a trial fails when any process errs or falls
    back to the CasADi interface, or a failure marker is left in the cache.
    """
    ctx = multiprocessing.get_context("fork")
    failures = 0
    details: list[str] = []
    for t in range(trials):
        root = workdir / f"cold{t:03d}"
        barrier = ctx.Barrier(processes)
        queue = ctx.Queue()
        procs = [ctx.Process(target=_cold_build, args=(str(root), barrier, queue)) for _ in range(processes)]
        for p in procs:
            p.start()
        answers = [queue.get(timeout=120) for _ in procs]
        for p in procs:
            p.join(30)
        markers = list(root.glob(codegen.FAILED_PREFIX + "*"))
        bad = [a for a in answers if a[0] != "ok"]
        if bad or markers:
            failures += 1
            details.append(f"trial {t}: {bad or markers}")
        shutil.rmtree(root, ignore_errors=True)
    return trials, failures, details
