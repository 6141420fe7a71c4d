"""Which HPIPM and BLASFEO the direct QP loop is compiled against.

By default the loop of ``ocp_qp.c`` links CasADi's own HPIPM and BLASFEO
(its wheels ship both). That BLASFEO is built for its generic target, plain
C kernels that suit every machine and are about half of HPIPM's time.
``$VPBO_HPIPM_DIR`` names another installation, typically one built for the
machine: an acados install (``$ACADOS_SOURCE_DIR``, with ``lib/`` and
``include/{blasfeo,hpipm}/include/``) or any directory holding
``libhpipm`` and ``libblasfeo`` and their headers, flat or under ``lib/`` and
``include/``. The BLASFEO target and the HPIPM interface version are read
from the headers, the CPU features the target needs are checked against
the machine, and both libraries' bytes enter the solver cache key, so a
rebuilt installation is a new cache entry.

HPIPM's libraries share one soname, so a process can hold only one HPIPM:
:func:`ensure_loadable` refuses to load a planner library against another
installation than the one already mapped into the process.
"""

from __future__ import annotations

import hashlib
import os
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from vpbo.errors import ConfigError, InstalledHpipmWarning

ENV = "VPBO_HPIPM_DIR"
"""Environment variable naming an HPIPM and BLASFEO installation other than CasADi's."""

HEADERS: tuple[str, ...] = ("hpipm_d_ocp_qp_ipm.h", "hpipm_d_ocp_qp_dim.h", "blasfeo_target.h")
"""Headers the direct QP loop needs."""

LIBRARIES: tuple[str, ...] = ("libhpipm", "libblasfeo")
"""Libraries the direct QP loop links, without their suffix."""

CPU_FLAGS: dict[str, tuple[str, ...]] = {
    "SSE3": ("pni", "sse3"), "AVX": ("avx",), "AVX2": ("avx2",), "FMA": ("fma",),
    "VFPv3": ("vfpv3",), "VFPv4": ("vfpv4",), "NEON": ("neon", "asimd"), "NEONv2": ("asimd",),
}
"""BLASFEO's ``TARGET_NEED_FEATURE_*`` names and the ``/proc/cpuinfo`` flags that provide them."""


@dataclass(frozen=True)
class HpipmInstall:
    """One HPIPM and BLASFEO installation the direct QP loop can be built against.

    Attributes
    ----------
    includes
        Directories holding :data:`HEADERS`.
    lib
        Directory holding ``libhpipm`` and ``libblasfeo``.
    origin
        ``"casadi"`` for CasADi's own, else the path ``$VPBO_HPIPM_DIR`` named.
    target
        BLASFEO's target (``"GENERIC"``, ``"X64_INTEL_HASWELL"``, ...).
    features
        CPU features that target needs (BLASFEO's names: ``"AVX2"``, ``"FMA"``, ...).
    dim_nsbx
        True when HPIPM's ``d_ocp_qp_dim_set_all`` takes the soft-constraint
        counts per kind (``nsbx, nsbu, nsg``; HPIPM from 0.1.3) rather than one ``ns``.
    """

    includes: tuple[Path, ...]
    lib: Path
    origin: str
    target: str
    features: tuple[str, ...]
    dim_nsbx: bool

    @property
    def default(self) -> bool:
        """True for CasADi's own installation."""
        return self.origin == "casadi"

    def flags(self) -> tuple[str, ...]:
        """Compiler and linker flags for the direct QP loop against this installation."""
        includes = tuple(dict.fromkeys(f"-I{p}" for p in self.includes))
        if self.default:  # the flags of every earlier release: their cache entries stay valid
            return (*includes, f"-L{self.lib}", f"-Wl,-rpath,{self.lib}", "-lhpipm", "-lblasfeo")
        define = ("-DVPBO_HPIPM_NSBX",) if self.dim_nsbx else ()
        # BLASFEO stays a direct dependency, so HPIPM finds it through this library's rpath
        return (*includes, *define, f"-L{self.lib}", f"-Wl,-rpath,{self.lib}",
                "-Wl,--no-as-needed", "-lhpipm", "-lblasfeo", "-Wl,--as-needed")

    def fingerprint(self) -> str:
        """SHA-256 over both libraries' bytes ("" for CasADi's, which its version identifies)."""
        if self.default:
            return ""
        digest = hashlib.sha256()
        for name in LIBRARIES:
            path = _library(self.lib, name)
            if path is not None:
                digest.update(path.read_bytes())
            digest.update(b"\0")
        return digest.hexdigest()


def _library(directory: Path, name: str) -> Path | None:
    """The shared library ``name`` in ``directory`` (``.so``, else a versioned or ``.dylib`` one)."""
    for pattern in (f"{name}.so", f"{name}.so.*", f"{name}.dylib"):
        found = sorted(directory.glob(pattern))
        if found:
            return found[0]
    return None


def _read(include_dirs: tuple[Path, ...], header: str) -> str:
    for d in include_dirs:
        if (d / header).is_file():
            return (d / header).read_text(errors="replace")
    return ""


def _describe(includes: tuple[Path, ...], lib: Path, origin: str) -> HpipmInstall:
    target_h = _read(includes, "blasfeo_target.h")
    targets = [t for t in re.findall(r"#define\s+TARGET_([A-Z0-9_]+)\s*$", target_h, re.M)
               if not t.startswith("NEED_FEATURE")]
    target = next((t for t in targets if t != "PHANTOM"), "unknown")
    features = tuple(re.findall(r"#define\s+TARGET_NEED_FEATURE_([A-Za-z0-9]+)\s+1", target_h))
    dim_h = _read(includes, "hpipm_d_ocp_qp_dim.h")
    dim_nsbx = re.search(r"d_ocp_qp_dim_set_all\([^)]*\bnsbx\b", dim_h) is not None
    return HpipmInstall(includes=includes, lib=lib, origin=origin, target=target, features=features,
                        dim_nsbx=dim_nsbx)


def casadi_dir() -> Path:
    """CasADi's package directory, which holds its HPIPM, BLASFEO and ``conic`` plugins."""
    return Path(ca.__file__).resolve().parent


def casadi_install() -> HpipmInstall | None:
    """CasADi's own HPIPM and BLASFEO, or None when its package ships no headers or libraries."""
    root = casadi_dir()
    include = root / "include"
    if not all((include / h).is_file() for h in ("hpipm_d_ocp_qp_ipm.h", "blasfeo_target.h")):
        return None
    if not all(any(root.glob(f"{name}.*")) for name in LIBRARIES):
        return None
    return _describe((include,), root, "casadi")


def cpu_flags() -> set[str] | None:
    """The CPU's feature flags from ``/proc/cpuinfo``, or None where there is none."""
    try:
        text = Path("/proc/cpuinfo").read_text(errors="replace")
    except OSError:
        return None
    flags: set[str] = set()
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key.strip().lower() in ("flags", "features"):
            flags.update(value.split())
    return flags or None


def missing_features(features: tuple[str, ...]) -> list[str]:
    """Those of BLASFEO's CPU ``features`` (its names: ``"AVX2"``, ``"FMA"``, ...) this CPU lacks; none where
    ``/proc/cpuinfo`` cannot tell."""
    flags = cpu_flags()
    if flags is None:
        return []
    return [f for f in features if not flags.intersection(CPU_FLAGS.get(f, (f.lower(),)))]


def from_directory(root: Path, where: str | None = None) -> HpipmInstall:
    """The installation in ``root``, checked: headers, libraries and the CPU features its BLASFEO needs.

    ``where`` names the installation in messages (default ``$VPBO_HPIPM_DIR=root``).

    Raises
    ------
    ConfigError
        Something is missing, or this CPU cannot run the BLASFEO target.
    """
    where = f"{ENV}={root}" if where is None else where
    if not root.is_dir():
        raise ConfigError(f"{where}: not a directory; unset {ENV} to use CasADi's HPIPM")
    candidates = [root / "include", root / "include" / "blasfeo" / "include",
                  root / "include" / "hpipm" / "include", root / "blasfeo" / "include",
                  root / "hpipm" / "include", root]
    includes: list[Path] = []
    for header in HEADERS:
        found = next((d for d in candidates if (d / header).is_file()), None)
        if found is None:
            raise ConfigError(f"{where}: no {header} in it or in include/, include/blasfeo/include/ "
                              f"or include/hpipm/include/ (expected an acados or HPIPM install)")
        includes.append(found)
    lib = next((d for d in (root / "lib", root) if all(_library(d, n) for n in LIBRARIES)), None)
    if lib is None:
        raise ConfigError(f"{where}: no libhpipm and libblasfeo shared libraries in it or in lib/")
    install = _describe(tuple(includes), lib.resolve(), str(root.absolute()))  # never "casadi"
    missing = missing_features(install.features)
    if missing:
        raise ConfigError(
            f"{where}: its BLASFEO is built for {install.target}, which needs "
            f"{', '.join(install.features)}; this CPU lacks {', '.join(missing)}: build BLASFEO for "
            f"this machine (TARGET=X64_AUTOMATIC) or unset {ENV}"
        )
    return install


def resolve(installed: Path | None = None) -> HpipmInstall | None:
    """The installation to build against.

    ``$VPBO_HPIPM_DIR``'s when set, else the one in ``installed`` when that exists (the directory
    ``vpbo hpipm install`` fills, :func:`vpbo.planner.codegen.hpipm_paths`), else CasADi's (or None).
    An installed directory that is unusable on this machine (damaged, or its BLASFEO needs CPU
    features this one lacks, as on a cache shared by several machines) gives an
    :class:`InstalledHpipmWarning` and CasADi's: it is a speed-up, not a demand like the variable.

    Raises
    ------
    ConfigError
        The directory ``$VPBO_HPIPM_DIR`` names is not a usable installation.
    """
    named = os.environ.get(ENV, "").strip()
    if named:
        return from_directory(Path(named).expanduser())
    if installed is not None and os.path.lexists(installed):
        try:
            return from_directory(installed, f"{installed} (vpbo hpipm install)")
        except ConfigError as exc:
            warnings.warn(f"{exc}; the planner uses CasADi's HPIPM instead (vpbo hpipm install again, "
                          "or vpbo hpipm remove)", InstalledHpipmWarning, stacklevel=2)
    return casadi_install()


def loaded_hpipm() -> tuple[Path, ...]:
    """Directories of the ``libhpipm`` libraries mapped into this process (empty off Linux)."""
    try:
        text = Path("/proc/self/maps").read_text()
    except OSError:
        return ()
    dirs: set[Path] = set()
    for line in text.splitlines():
        fields = line.split(None, 5)  # address, perms, offset, device, inode, path
        if len(fields) == 6 and Path(fields[5]).name.startswith("libhpipm."):
            dirs.add(Path(fields[5]).resolve().parent)
    return tuple(sorted(dirs))


def ensure_loadable(lib: Path) -> None:
    """Refuse a library linked against the HPIPM in ``lib`` when this process already maps another ``libhpipm``.

    The new library would bind to the one mapped (one soname), with another
    interface version, and crash.

    Raises
    ------
    ConfigError
        Another HPIPM is mapped.
    """
    other = [d for d in loaded_hpipm() if d != lib.resolve()]
    if other:
        raise ConfigError(
            f"this process already uses the HPIPM in {other[0]}, and HPIPM cannot be loaded twice; "
            f"a planner linked against {lib} needs a process of its own (set or unset {ENV} "
            "before the first planner is built)")
