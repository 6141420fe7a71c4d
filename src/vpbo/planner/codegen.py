"""Code generation, compilation and the on-disk cache of compiled solvers.

The stage functions of :mod:`vpbo.planner.ocp` are generated to C, compiled
into a shared library and loaded with :func:`casadi.external`, as three
explicit steps. When CasADi ships HPIPM's headers and libraries (its wheels
do), the library also holds the QP loop of ``ocp_qp.c`` (linearisation,
QP assembly and HPIPM, see :mod:`vpbo.planner.hpipm`) compiled against
CasADi's HPIPM, so one tick is one call into C. A compiled library is cached under a hash of everything
that shapes it (formulation, friction option, the generated source itself,
the CasADi version, the compiler and its flags), with a manifest holding
the library's SHA-256. An entry is built in a private temporary directory
and renamed into place, so concurrent processes share it safely; a library
is loaded only after its manifest and checksum match, and a corrupt or
mismatched entry is rebuilt.

When no C compiler is found, :func:`load_stage_functions` warns and returns
the uncompiled CasADi functions.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from vpbo._config import atomic_write_text
from vpbo.errors import CompileError
from vpbo.planner.ocp import StageLayout, build_stage_functions

QP_SOURCE = Path(__file__).with_name("ocp_qp.c")
"""C source of the direct HPIPM QP loop, appended to the generated stage code."""

CFLAGS: tuple[str, ...] = ("-O2", "-fPIC", "-shared", "-fno-math-errno")
"""Compiler flags for the generated code."""

MANIFEST = "manifest.json"
LIBRARY = "libvpbo_stage.so"
FAILED_PREFIX = "direct-qp-failed-"
"""Prefix of the file that records, per cache key, that the direct QP loop did not build or load."""


class CompilerMissingWarning(UserWarning):
    """No C compiler: the planner runs its uncompiled CasADi functions."""


class DirectQpWarning(UserWarning):
    """The direct HPIPM QP loop could not be built: the planner uses CasADi's HPIPM interface."""


def hpipm_paths() -> tuple[Path, Path] | None:
    """CasADi's HPIPM include and library directories, or None when it ships none."""
    root = Path(ca.__file__).resolve().parent
    include = root / "include"
    headers = ("hpipm_d_ocp_qp_ipm.h", "blasfeo_target.h")
    if not all((include / h).is_file() for h in headers):
        return None
    if not (any(root.glob("libhpipm.*")) and any(root.glob("libblasfeo.*"))):
        return None
    return include, root


def cache_dir() -> Path:
    """The solver cache directory.

    ``$VPBO_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/vpbo`` or ``~/.cache/vpbo``.
    """
    env = os.environ.get("VPBO_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "vpbo"


def find_compiler() -> str | None:
    """Path of the C compiler (``$CC``, else ``cc``, ``gcc`` or ``clang``), or None."""
    candidates = [os.environ["CC"]] if os.environ.get("CC") else ["cc", "gcc", "clang"]
    for name in candidates:
        path = shutil.which(name)
        if path:
            return path
    return None


@dataclass(frozen=True)
class GeneratedCode:
    """C source of the stage functions, not yet compiled.

    Attributes
    ----------
    source
        The C code.
    key
        Cache key: SHA-256 over the source, the CasADi version, the
        compiler identity and the flags.
    layout
        Sizes of the generated functions.
    compiler
        Compiler path used for the key.
    direct_qp
        True when the source includes the direct HPIPM QP loop.
    link_flags
        Compiler flags for CasADi's HPIPM headers and libraries that the
        direct loop is compiled against and linked to (empty without it).
    """

    source: str
    key: str
    layout: StageLayout
    compiler: str
    direct_qp: bool = False
    link_flags: tuple[str, ...] = ()


@dataclass(frozen=True)
class StageFunctions:
    """The stage and terminal functions ready to evaluate.

    Attributes
    ----------
    stage, terminal
        CasADi functions (compiled externals, or the SX originals).
    layout
        Output packing.
    compiled
        True when loaded from a compiled library.
    compile_time
        Wall time spent compiling in this call [s] (0 on a cache hit).
    path
        Library path, or None when uncompiled.
    direct_qp
        True when the library also holds the direct HPIPM QP loop
        (:class:`vpbo.planner.hpipm.DirectQp`).
    """

    stage: ca.Function
    terminal: ca.Function
    layout: StageLayout
    compiled: bool
    compile_time: float = 0.0
    path: Path | None = None
    direct_qp: bool = False


def _compiler_id(compiler: str) -> str:
    try:
        out = subprocess.run([compiler, "--version"], capture_output=True, text=True, timeout=20)
        return out.stdout.splitlines()[0] if out.stdout else compiler
    except (OSError, subprocess.SubprocessError):
        return compiler


def _layout_defines(layout: StageLayout) -> str:
    """``#define`` lines with the sizes and block offsets ``ocp_qp.c`` expects."""
    sizes = {"NX": layout.nx, "NU": layout.nu, "NG": layout.ng, "NP": layout.np_stage,
             "NOUT": layout.n_out, "NOUT_T": layout.n_out_terminal}
    lines = [f"#define VPBO_{name} {value}" for name, value in sizes.items()]
    lines += [f"#define VPBO_OFF_{name.upper()} {start}" for name, (start, _, _) in layout.offsets().items()]
    lines += [
        f"#define VPBO_OFFT_{name.upper()} {start}"
        for name, (start, _, _) in layout.offsets(terminal=True).items()
    ]
    return "\n".join(lines) + "\n"


def generate(
    formulation: str, friction_aware: bool, compiler: str, direct_qp: bool | None = None
) -> GeneratedCode:
    """Generate the C code of the stage functions (step 1 of 3).

    Parameters
    ----------
    formulation, friction_aware
        The OCP (see :func:`~vpbo.planner.ocp.build_stage_functions`).
    compiler
        The compiler that will build it (part of the cache key).
    direct_qp
        Append the direct HPIPM QP loop: None when CasADi ships HPIPM
        (:func:`hpipm_paths`), False never, True always (a build then fails
        without HPIPM).
    """
    stage, terminal, layout = build_stage_functions(formulation, friction_aware)
    paths = hpipm_paths() if direct_qp is not False else None
    if direct_qp is None:
        direct_qp = paths is not None
    link_flags: tuple[str, ...] = ()
    if direct_qp and paths is not None:
        include, lib = paths
        link_flags = (f"-I{include}", f"-L{lib}", f"-Wl,-rpath,{lib}", "-lhpipm", "-lblasfeo")
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator("vpbo_stage.c", {"with_header": False, "casadi_real": "double"})
        cg.add(stage)
        cg.add(terminal)
        path = cg.generate(tmp + os.sep)
        source = Path(path).read_text()
    if direct_qp:
        source += "\n" + _layout_defines(layout) + QP_SOURCE.read_text()
    digest = hashlib.sha256()
    flags = " ".join([*CFLAGS, *link_flags])
    for part in (source, ca.__version__, _compiler_id(compiler), flags, sys.platform):
        digest.update(part.encode())
        digest.update(b"\0")
    return GeneratedCode(
        source=source, key=digest.hexdigest()[:24], layout=layout, compiler=compiler,
        direct_qp=direct_qp, link_flags=link_flags,
    )


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 16), b""):
            h.update(chunk)
    return h.hexdigest()


def _entry_ok(entry: Path, code: GeneratedCode) -> bool:
    try:
        manifest = json.loads((entry / MANIFEST).read_text())
    except (OSError, ValueError):
        return False
    if not isinstance(manifest, dict) or manifest.get("key") != code.key:
        return False
    lib = entry / LIBRARY
    try:
        return lib.is_file() and manifest.get("sha256") == _sha256(lib)
    except OSError:
        return False


def build(code: GeneratedCode, root: Path | None = None) -> tuple[Path, float]:
    """Compile generated code into the cache, unless a valid entry exists (step 2 of 3).

    Returns
    -------
    The library path and the compile wall time [s] (0 on a cache hit).
    """
    root = cache_dir() if root is None else root
    root.mkdir(parents=True, exist_ok=True, mode=0o700)
    try:
        os.chmod(root, 0o700)
    except OSError:
        pass
    entry = root / code.key
    if _entry_ok(entry, code):
        return entry / LIBRARY, 0.0
    t0 = time.perf_counter()
    tmp = Path(tempfile.mkdtemp(prefix=f".build-{code.key}-", dir=root))
    try:
        (tmp / "vpbo_stage.c").write_text(code.source)
        cmd = [code.compiler, *CFLAGS, "vpbo_stage.c", "-o", LIBRARY, *code.link_flags, "-lm"]
        res = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True)
        if res.returncode != 0:
            raise CompileError(
                f"compiling the planner failed ({' '.join(cmd)}): {res.stderr.strip()[:500]}"
            )
        manifest = {
            "key": code.key,
            "sha256": _sha256(tmp / LIBRARY),
            "formulation": code.layout.formulation,
            "friction_aware": code.layout.friction_aware,
            "direct_qp": code.direct_qp,
            "casadi": ca.__version__,
            "compiler": _compiler_id(code.compiler),
            "cflags": list(CFLAGS),
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        }
        (tmp / MANIFEST).write_text(json.dumps(manifest, indent=2))
        elapsed = time.perf_counter() - t0
        if entry.exists():
            shutil.rmtree(entry, ignore_errors=True)
        try:
            os.rename(tmp, entry)
        except OSError:
            if not _entry_ok(entry, code):
                raise
            shutil.rmtree(tmp, ignore_errors=True)
        return entry / LIBRARY, elapsed
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def load(path: Path, code: GeneratedCode) -> StageFunctions:
    """Load a compiled library after checking its manifest (step 3 of 3)."""
    entry = path.parent
    if not _entry_ok(entry, code):
        raise CompileError(f"{path}: cache entry does not match its manifest; refusing to load")
    stage = ca.external("vpbo_stage", str(path))
    terminal = ca.external("vpbo_terminal", str(path))
    return StageFunctions(stage, terminal, code.layout, compiled=True, path=path, direct_qp=code.direct_qp)


def load_stage_functions(
    formulation: str, friction_aware: bool, *, compile: bool = True, root: Path | None = None
) -> StageFunctions:
    """Generate, build (or fetch from the cache) and load the stage functions.

    Parameters
    ----------
    formulation
        ``"vpmpcc"`` or ``"mpcc"``.
    friction_aware
        Include the friction constraint.
    compile
        False returns the uncompiled CasADi functions.
    root
        Cache directory (default :func:`cache_dir`).
    """
    compiler = find_compiler() if compile else None
    if compiler is None:
        if compile:
            warnings.warn(
                "no C compiler found (set CC or install gcc); the planner runs uncompiled and slower",
                CompilerMissingWarning,
                stacklevel=2,
            )
        stage, terminal, layout = build_stage_functions(formulation, friction_aware)
        return StageFunctions(stage, terminal, layout, compiled=False)
    code = generate(formulation, friction_aware, compiler)
    if code.direct_qp:
        root = cache_dir() if root is None else root
        marker = root / f"{FAILED_PREFIX}{code.key}.txt"
        try:
            if marker.is_file():
                raise CompileError(marker.read_text().strip())
            return _build_and_load(code, root)
        except (CompileError, RuntimeError) as exc:
            if not marker.is_file():
                atomic_write_text(marker, f"{exc}\n")
            warnings.warn(
                f"the direct HPIPM QP loop is not available ({str(exc)[:300]}; recorded in {marker}, "
                "delete it to retry); the planner uses CasADi's HPIPM interface, which is slower",
                DirectQpWarning,
                stacklevel=2,
            )
            code = generate(formulation, friction_aware, compiler, direct_qp=False)
    return _build_and_load(code, root)


def _build_and_load(code: GeneratedCode, root: Path | None) -> StageFunctions:
    """Steps 2 and 3: :func:`build` (or the cache hit), then :func:`load`, with the compile time."""
    path, elapsed = build(code, root)
    return dataclasses.replace(load(path, code), compile_time=elapsed)
