"""Code generation, compilation and the on-disk cache of compiled solvers.

The stage functions of :mod:`vpbo.planner.ocp` are generated to C, compiled
into a shared library and loaded with :func:`casadi.external`, as three
explicit steps. When CasADi ships HPIPM's headers and libraries (its wheels
do), the library also holds the QP loop of ``ocp_qp.c`` (linearisation,
QP assembly and HPIPM, see :mod:`vpbo.planner.hpipm`) compiled against
CasADi's HPIPM, or the one ``$VPBO_HPIPM_DIR`` names (:mod:`vpbo.planner.hpipm_build`),
so one tick is one call into C. A compiled library is cached under a hash of everything
that shapes it (formulation, friction option, the generated source itself,
the CasADi version, the compiler and its flags), with a manifest holding
the library's keyed checksum (HMAC-SHA256 under a secret kept in the
cache). An entry is built in a private temporary directory and published
with one rename, so concurrent processes share it safely and no process ever
deletes an entry another has published and may be loading. A library is
loaded only when its entry is a real directory owned by the current user and
writable by nobody else, and its manifest and checksum match; anything else
is rebuilt.

When no C compiler is found, :func:`load_stage_functions` warns and returns
the uncompiled CasADi functions.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import hashlib
import hmac
import json
import os
import secrets
import shutil
import stat
import subprocess
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from vpbo._build_lock import build_lock
from vpbo._config import atomic_write_text
from vpbo.errors import CompileError, ConfigError
from vpbo.planner import hpipm_build
from vpbo.planner.hpipm_build import HpipmInstall
from vpbo.planner.ocp import StageLayout, build_stage_functions

QP_SOURCE = Path(__file__).with_name("ocp_qp.c")
"""C source of the direct HPIPM QP loop, appended to the generated stage code."""

CFLAGS: tuple[str, ...] = ("-O2", "-fPIC", "-shared", "-fno-math-errno")
"""Compiler flags for the generated code."""

MANIFEST = "manifest.json"
LIBRARY = "libvpbo_stage.so"
FAILED_PREFIX = "direct-qp-failed-"
"""Prefix of the file that records, per cache key, that the direct QP loop did not build or load."""

KEY_FILE = ".checksum-key"
"""File of the cache's secret key for the libraries' checksums (0600)."""

FAILED_ATTEMPTS = 2
"""Attempts at the direct QP loop per vpbo version before its failure marker is final [-]."""


class CompilerMissingWarning(UserWarning):
    """No C compiler: the planner runs its uncompiled CasADi functions."""


class DirectQpWarning(UserWarning):
    """The direct HPIPM QP loop could not be built: the planner uses CasADi's HPIPM interface."""


HPIPM_DIR = "hpipm"
"""The directory of the solver cache that ``vpbo hpipm install`` fills (:mod:`vpbo.planner.hpipm_install`)."""


def hpipm_paths() -> HpipmInstall | None:
    """The HPIPM and BLASFEO the direct QP loop is built against (:func:`vpbo.planner.hpipm_build.resolve`).

    ``$VPBO_HPIPM_DIR``'s installation when set, else the one ``vpbo hpipm install`` put in the
    solver cache's :data:`HPIPM_DIR`, else CasADi's, or None when CasADi ships none.

    Raises
    ------
    ConfigError
        The named or installed installation is unusable, or the installed one is not the user's
        own or is writable by others (its libraries are loaded into the process).
    """
    installed = cache_dir() / HPIPM_DIR
    if not os.environ.get(hpipm_build.ENV, "").strip() and os.path.lexists(installed):
        why = _untrusted(installed, "dir")
        if why is not None:
            raise ConfigError(f"{installed} (vpbo hpipm install): refused: it {why}; "
                              "remove it with vpbo hpipm remove")
    return hpipm_build.resolve(installed)


def cache_dir() -> Path:
    """The solver cache directory: the ``vpbo`` subdirectory of a base directory.

    The base is ``$VPBO_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME``, else
    ``~/.cache``. vpbo creates the ``vpbo`` subdirectory itself (mode 0700)
    and never changes the mode of the base, which may be shared (``/tmp``).
    """
    base = os.environ.get("VPBO_CACHE_DIR") or os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "vpbo"


def _vpbo_version() -> str:
    try:
        from importlib.metadata import version

        return version("vpbo")
    except Exception:  # pragma: no cover - not installed as a distribution
        return "unknown"


def _untrusted(path: Path, kind: str) -> str | None:
    """Why ``path`` cannot be trusted as a cache ``kind`` (``"dir"`` or ``"file"``), or None.

    It must exist as itself (not through a symlink), be of that kind, be
    owned by the current user and be writable by nobody else.
    """
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return "missing"
    except OSError as exc:
        return f"cannot stat ({exc.strerror or exc})"
    if stat.S_ISLNK(st.st_mode):
        return "is a symbolic link"
    if kind == "dir" and not stat.S_ISDIR(st.st_mode):
        return "is not a directory"
    if kind == "file" and not stat.S_ISREG(st.st_mode):
        return "is not a regular file"
    if hasattr(os, "geteuid") and st.st_uid != os.geteuid():
        return f"is owned by uid {st.st_uid}, not by the current user"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return f"is writable by group or others (mode {stat.S_IMODE(st.st_mode):04o})"
    return None


def _secure_root(root: Path) -> Path:
    """Create the cache directory (0700) if missing, else check that it can be trusted.

    Raises
    ------
    CompileError
        The directory is a symlink, not ours, or writable by others.
    """
    if not os.path.lexists(root):
        root.parent.mkdir(parents=True, exist_ok=True)
        try:
            os.mkdir(root, 0o700)
            os.chmod(root, 0o700)  # the directory is ours: no umask in its mode
        except FileExistsError:
            pass
        except OSError as exc:
            raise CompileError(f"{root}: cannot create the solver cache ({exc.strerror or exc})") from None
    why = _untrusted(root, "dir")
    if why is not None:
        raise CompileError(
            f"{root}: solver cache refused: it {why}; point VPBO_CACHE_DIR at a directory of your own"
        )
    return root


def _checksum_key(root: Path) -> bytes:
    """The cache's secret key, created (32 random bytes, 0600) on first use."""
    path = root / KEY_FILE
    if not os.path.lexists(path):
        fd, tmp = tempfile.mkstemp(prefix=".key-", dir=root)
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(secrets.token_bytes(32))
                fh.flush()
                os.fsync(fh.fileno())
            os.chmod(tmp, 0o600)
            try:
                os.link(tmp, path)  # never replaces a key another process made first
            except FileExistsError:
                pass
        finally:
            os.unlink(tmp)
    why = _untrusted(path, "file")
    if why is None and stat.S_IMODE(os.lstat(path).st_mode) & 0o077:
        why = "is readable by group or others"
    if why is not None:
        raise CompileError(f"{path}: solver cache key refused: it {why}; delete it")
    key = path.read_bytes()
    if len(key) != 32:
        raise CompileError(f"{path}: solver cache key is damaged; delete it")
    return key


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
        Compiler flags for the HPIPM headers and libraries that the
        direct loop is compiled against and linked to (empty without it).
    hpipm
        That HPIPM installation (None without the direct loop).
    """

    source: str
    key: str
    layout: StageLayout
    compiler: str
    direct_qp: bool = False
    link_flags: tuple[str, ...] = ()
    hpipm: HpipmInstall | None = None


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


def _casadi_version() -> str:
    """CasADi's version (part of the cache key); its type stubs do not declare ``__version__``."""
    return str(ca.__version__)  # type: ignore[attr-defined]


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
    formulation: str, friction_aware: bool, compiler: str, direct_qp: bool | None = None,
    model: str = "kinematic", regularization: str = "step",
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
    model
        The prediction model (:data:`~vpbo.planner.ocp.MODELS`).
    regularization
        Where the regularisation acts (:data:`~vpbo.planner.ocp.REGULARIZATIONS`).
    """
    stage, terminal, layout = build_stage_functions(formulation, friction_aware, model, regularization)
    install = hpipm_paths() if direct_qp is not False else None
    if direct_qp is None:
        direct_qp = install is not None
    link_flags: tuple[str, ...] = ()
    if direct_qp and install is not None:
        link_flags = install.flags()
    else:
        install = None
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
    fingerprint = install.fingerprint() if install is not None else ""
    parts = (source, _casadi_version(), _compiler_id(compiler), flags, sys.platform)
    for part in (*parts, fingerprint) if fingerprint else parts:
        digest.update(part.encode())
        digest.update(b"\0")
    return GeneratedCode(
        source=source, key=digest.hexdigest()[:24], layout=layout, compiler=compiler,
        direct_qp=direct_qp, link_flags=link_flags, hpipm=install,
    )


def _sha256(path: Path, key: bytes | None = None) -> str:
    """SHA-256 of a file, or its HMAC-SHA256 under ``key``."""
    h = hmac.new(key, digestmod=hashlib.sha256) if key is not None else hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 16), b""):
            h.update(chunk)
    return h.hexdigest()


def entry_problem(entry: Path, code: GeneratedCode, key: bytes) -> str | None:
    """Why the cache entry ``entry`` cannot be loaded for ``code``, or None when it can.

    The entry, its manifest and its library must each be a real directory or
    file (no symlink) owned by the current user and writable by nobody else;
    the manifest must name ``code.key`` and the library's HMAC-SHA256 under
    the cache's key must match the manifest's ``hmac``.
    """
    for path, kind in ((entry, "dir"), (entry / MANIFEST, "file"), (entry / LIBRARY, "file")):
        why = _untrusted(path, kind)
        if why is not None:
            return f"{path.name} {why}"
    try:
        manifest = json.loads((entry / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return "manifest.json is not valid JSON"
    if not isinstance(manifest, dict) or manifest.get("key") != code.key:
        return "manifest.json is for another key"
    try:
        digest = _sha256(entry / LIBRARY, key)
    except OSError as exc:
        return f"{LIBRARY} cannot be read ({exc.strerror or exc})"
    if not hmac.compare_digest(str(manifest.get("hmac", "")), digest):
        return f"{LIBRARY} does not match the checksum in manifest.json"
    return None


def _entry_ok(entry: Path, code: GeneratedCode, key: bytes) -> bool:
    return entry_problem(entry, code, key) is None


def _remove_stale(entry: Path, root: Path) -> None:
    """Move an invalid entry out of the way with one rename, then delete the moved copy.

    Only the process whose rename succeeded deletes it, and a valid entry is
    never touched (the caller checked it just before).
    """
    stale = root / f".stale-{entry.name}-{secrets.token_hex(4)}"
    try:
        os.rename(entry, stale)
    except FileNotFoundError:
        return
    if os.path.islink(stale) or not stale.is_dir():
        stale.unlink()
    else:
        shutil.rmtree(stale, ignore_errors=True)


def build(code: GeneratedCode, root: Path | None = None) -> tuple[Path, float]:
    """Compile generated code into the cache, unless a valid entry exists (step 2 of 3).

    The library is compiled in a private temporary directory of the cache
    and published with one ``rename``. A process that finds another compiling
    the same entry waits for it (:func:`vpbo._build_lock.build_lock`) and uses
    its entry; when another process published a valid entry meanwhile all the
    same, that one is used and this build discarded; an entry that fails
    :func:`entry_problem` is moved aside and replaced.

    Returns
    -------
    The library path and the compile wall time [s], the wait included (0 on a cache hit).
    """
    root = _secure_root(cache_dir() if root is None else root)
    key = _checksum_key(root)
    entry = root / code.key
    if _entry_ok(entry, code, key):
        return entry / LIBRARY, 0.0
    t0 = time.perf_counter()
    with build_lock(root, code.key):
        if _entry_ok(entry, code, key):  # compiled by the process this one waited for
            return entry / LIBRARY, time.perf_counter() - t0
        tmp = Path(tempfile.mkdtemp(prefix=f".build-{code.key}-", dir=root))
        try:
            (tmp / "vpbo_stage.c").write_text(code.source)
            cmd = [code.compiler, *CFLAGS, "vpbo_stage.c", "-o", LIBRARY, *code.link_flags, "-lm"]
            res = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True)
            if res.returncode != 0:
                raise CompileError(
                    f"compiling the planner failed ({' '.join(cmd)}): {res.stderr.strip()[:500]}"
                )
            os.chmod(tmp / LIBRARY, 0o700)
            manifest = {
                "key": code.key,
                "hmac": _sha256(tmp / LIBRARY, key),
                "sha256": _sha256(tmp / LIBRARY),
                "formulation": code.layout.formulation,
                "friction_aware": code.layout.friction_aware,
                "model": code.layout.model,
                "regularization": code.layout.regularization,
                "direct_qp": code.direct_qp,
                "casadi": _casadi_version(),
                "compiler": _compiler_id(code.compiler),
                "cflags": list(CFLAGS),
                "hpipm": None if code.hpipm is None else code.hpipm.origin,
                "blasfeo_target": None if code.hpipm is None else code.hpipm.target,
                "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            }
            (tmp / MANIFEST).write_text(json.dumps(manifest, indent=2))
            os.chmod(tmp / MANIFEST, 0o600)
            elapsed = time.perf_counter() - t0
            for _ in range(3):
                if _entry_ok(entry, code, key):
                    return entry / LIBRARY, elapsed  # another process published first: use its entry
                if os.path.lexists(entry):
                    _remove_stale(entry, root)
                try:
                    os.rename(tmp, entry)
                    return entry / LIBRARY, elapsed
                except OSError as exc:
                    if exc.errno not in (errno.EEXIST, errno.ENOTEMPTY, errno.EISDIR, errno.ENOTDIR):
                        raise
            raise CompileError(f"{entry}: could not publish the compiled planner in the cache")
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)


def load(path: Path, code: GeneratedCode) -> StageFunctions:
    """Load a compiled library after checking its entry and manifest (step 3 of 3)."""
    entry = path.parent
    problem = entry_problem(entry, code, _checksum_key(_secure_root(entry.parent)))
    if problem is not None:
        raise CompileError(f"{path}: cache entry refused ({problem}); not loaded")
    if code.hpipm is not None:
        hpipm_build.ensure_loadable(code.hpipm.lib)
    stage = ca.external("vpbo_stage", str(path))
    terminal = ca.external("vpbo_terminal", str(path))
    return StageFunctions(stage, terminal, code.layout, compiled=True, path=path, direct_qp=code.direct_qp)


def _read_marker(marker: Path) -> dict[str, object] | None:
    """The failure marker of the direct QP loop, or None when absent, unreadable or untrusted."""
    if _untrusted(marker, "file") is not None:
        return None
    try:
        data = json.loads(marker.read_text(encoding="utf-8")[:10_000])
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def load_stage_functions(
    formulation: str, friction_aware: bool, *, compile: bool = True, root: Path | None = None,
    model: str = "kinematic", regularization: str = "step",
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
    model
        The prediction model (:data:`~vpbo.planner.ocp.MODELS`).
    regularization
        Where the regularisation acts (:data:`~vpbo.planner.ocp.REGULARIZATIONS`).
    """
    compiler = find_compiler() if compile else None
    if compiler is None:
        if compile:
            warnings.warn(
                "no C compiler found (set CC or install gcc); the planner runs uncompiled and slower",
                CompilerMissingWarning,
                stacklevel=2,
            )
        stage, terminal, layout = build_stage_functions(formulation, friction_aware, model, regularization)
        return StageFunctions(stage, terminal, layout, compiled=False)
    code = generate(formulation, friction_aware, compiler, model=model, regularization=regularization)
    if code.direct_qp:
        root = _secure_root(cache_dir() if root is None else root)
        marker = root / f"{FAILED_PREFIX}{code.key}.txt"
        record = _read_marker(marker)
        version = _vpbo_version()
        attempts = 0
        if record is not None and record.get("vpbo") == version:
            recorded = record.get("attempts")
            attempts = recorded if isinstance(recorded, int) else FAILED_ATTEMPTS
        try:
            if record is not None and attempts >= FAILED_ATTEMPTS:
                raise CompileError(str(record.get("reason", "recorded failure"))[:500])
            funcs = _build_and_load(code, root)
            if record is not None:
                with contextlib.suppress(OSError):
                    marker.unlink()  # the retry worked: the failure was transient
            return funcs
        except (CompileError, RuntimeError) as exc:
            if record is None or attempts < FAILED_ATTEMPTS:
                atomic_write_text(marker, json.dumps(
                    {"vpbo": version, "attempts": attempts + 1, "reason": str(exc)[:2000]}) + "\n")
            warnings.warn(
                f"the direct HPIPM QP loop is not available ({str(exc)[:300]}; recorded in {marker}, "
                "delete it to retry); the planner uses CasADi's HPIPM interface, which is slower",
                DirectQpWarning,
                stacklevel=2,
            )
            code = generate(formulation, friction_aware, compiler, direct_qp=False, model=model,
                            regularization=regularization)
    return _build_and_load(code, root)


def _build_and_load(code: GeneratedCode, root: Path | None) -> StageFunctions:
    """Steps 2 and 3: :func:`build` (or the cache hit), then :func:`load`, with the compile time."""
    path, elapsed = build(code, root)
    return dataclasses.replace(load(path, code), compile_time=elapsed)
