"""The simulator's RK4 sub-step compiled to C: the same floats as the Python step, several times faster.

:class:`~vpbo.sim.Simulator` integrates :func:`vpbo.sim.dynamics.build_rhs` by
RK4 on Python floats; about three quarters of that time is the four
right-hand-side calls of every sub-step. This module states the same
right-hand side on CasADi SX (:func:`rk4_function`: one sub-step, the
state, the command and the step in, the new state out, every constant of
:func:`~vpbo.sim.dynamics.rhs_constants` a parameter), generates C from it,
compiles it once into the solver cache (:func:`vpbo.planner.cache_dir`) and
calls it through ``ctypes``, one call per sub-step.

The same bits
-------------
The SX expressions repeat the Python ones operation for operation and in
the same order; the branches become selections (``c ? a : b`` in C, every
branch evaluated, the unused one discarded), the libm functions are the ones
Python's ``math`` calls, and the library is compiled without contraction into
fused multiply-adds (``-ffp-contract=off``). A sub-step then gives the Python
step's state to the last bit (``tests/test_sim_compiled.py`` holds it to that
on random states of every model variant, and a race to the same log). Because
the constants are parameters, one library serves every vehicle and plant.

The cache entry is the planner's kind: a directory named by a hash of the
source, the compiler and the flags, published by one ``rename`` and checked
(owner, mode, an HMAC of the library under the cache's key) before it is
loaded. Without a C compiler, or when the build fails, :func:`load_rk4` warns
(:class:`~vpbo.planner.codegen.CompilerMissingWarning`, as the planner does)
and returns ``None``: the simulator then runs its Python step.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path

import casadi as ca

from vpbo._build_lock import build_lock
from vpbo.errors import CompileError
from vpbo.planner.codegen import (
    CompilerMissingWarning,
    _casadi_version,
    _checksum_key,
    _compiler_id,
    _secure_root,
    _sha256,
    _untrusted,
    cache_dir,
    find_compiler,
)

__all__ = ["CONSTANT_NAMES", "Rk4Step", "load_rk4", "rk4_function"]

CONSTANT_NAMES: tuple[str, ...] = (
    "inv_m", "inv_iz", "lf", "lr", "inv_wb", "lr_wb", "fzf0", "fzr0", "lt", "muf", "mur", "linear", "csf",
    "csr", "inv_gf", "inv_gr", "bf", "cf", "ef", "br", "cr", "er", "inv_tau_s", "rate", "inv_tau_v",
    "inv_tau_b", "a0", "a0_v0", "switch", "v_switch", "a0_vs", "brake", "kd", "blend_low", "lo2", "hi2",
    "inv_band", "inv_relax",
)
"""The parameters of the compiled step, in order (the keys of :func:`~vpbo.sim.dynamics.rhs_constants`)."""

CFLAGS: tuple[str, ...] = ("-O2", "-fPIC", "-shared", "-ffp-contract=off")
"""Flags of the build: no fused multiply-adds, no fast math (the Python step's rounding)."""

LIBRARY = "libvpbo_sim.so"
_SOURCE = "vpbo_sim.c"
_MANIFEST = "manifest.json"
_ENTRY_PREFIX = "sim-"


def _clip(v: ca.SX, lo: ca.SX | float, hi: ca.SX | float) -> ca.SX:
    """``hi`` above ``hi``, ``lo`` below ``lo``, else ``v`` (a NaN stays NaN, as in the Python branches)."""
    return ca.if_else(v > hi, hi, ca.if_else(v < lo, lo, v))


def _rhs(k: Mapping[str, ca.SX], psi: ca.SX, vx: ca.SX, vy: ca.SX, r: ca.SX, delta: ca.SX, vc: ca.SX,
         dc: ca.SX, blend_low: ca.SX) -> tuple[ca.SX, ...]:
    """:func:`vpbo.sim.dynamics.build_rhs`'s right-hand side on SX, operation for operation."""
    ie = ca.if_else
    rate = k["rate"]
    dd = _clip((dc - delta) * k["inv_tau_s"], -rate, rate)
    linear = k["linear"] > 0.5
    v_now = ie(linear, ca.sqrt(vx * vx + vy * vy), vx)
    a = (vc - v_now) * ie(vc >= v_now, k["inv_tau_v"], k["inv_tau_b"])
    lim = ie(k["switch"] > 0.5, ie(v_now > k["v_switch"], k["a0_vs"] / v_now, k["a0"]), k["a0"] - k["a0_v0"] * vx)
    lim = _clip(lim, 0.0, k["a0"])
    brake = k["brake"]
    a = _clip(a, -brake, lim)
    kf = _clip(a * k["inv_gf"], -1.0, 1.0)
    kr = _clip(a * k["inv_gr"], -1.0, 1.0)
    muf, mur, fzf0, fzr0, inv_m = k["muf"], k["mur"], k["fzf0"], k["fzr0"], k["inv_m"]
    dz = k["lt"] * (kf * muf * fzf0 + kr * mur * fzr0) * inv_m
    fzf = fzf0 - dz
    fzr = fzr0 + dz
    fzf = ie(fzf < 0.0, 0.0, fzf)
    fzr = ie(fzr < 0.0, 0.0, fzr)
    fxf = kf * muf * fzf
    fxr = kr * mur * fzr
    kd = k["kd"]
    drag = kd * vx * ca.fabs(vx)
    c = ca.cos(psi)
    s = ca.sin(psi)
    xd = vx * c - vy * s
    yd = vx * s + vy * c
    sp2 = vx * vx + vy * vy
    u = (ca.sqrt(sp2) - blend_low) * k["inv_band"]
    w = ie(sp2 >= k["hi2"], 1.0, ie(sp2 <= k["lo2"], 0.0, u * u * (3.0 - 2.0 * u)))
    lf, lr, inv_iz = k["lf"], k["lr"], k["inv_iz"]
    # The gym's linear single-track model.
    sp = ca.sqrt(sp2)
    beta = ca.atan2(vy, vx)
    fyf = k["csf"] * fzf * (delta - beta - lf * r / sp)
    fyr = k["csr"] * fzr * (lr * r / sp - beta)
    spd = a - kd * sp2
    betad = (fyf + fyr) * inv_m / sp - r
    lin = (spd * ca.cos(beta) - vy * betad, spd * ca.sin(beta) + vx * betad, (lf * fyf - lr * fyr) * inv_iz)
    # The Magic Formula tyres.
    z = k["bf"] * (delta - ca.atan2(vy + lf * r, vx))
    fyf = muf * fzf * ca.sqrt(1.0 - kf * kf) * ca.sin(k["cf"] * ca.atan(z - k["ef"] * (z - ca.atan(z))))
    z = -k["br"] * ca.atan2(vy - lr * r, vx)
    fyr = mur * fzr * ca.sqrt(1.0 - kr * kr) * ca.sin(k["cr"] * ca.atan(z - k["er"] * (z - ca.atan(z))))
    cd = ca.cos(delta)
    sd = ca.sin(delta)
    ffx = fxf * cd - fyf * sd
    ffy = fxf * sd + fyf * cd
    pac = ((ffx + fxr) * inv_m - drag + vy * r, (ffy + fyr) * inv_m - vx * r, (lf * ffy - lr * fyr) * inv_iz)
    # The kinematic model of low speeds.
    td = ca.tan(delta)
    vxk = (fxf + fxr) * inv_m - drag
    q = (vxk * td + vx * dd * (1.0 + td * td)) * k["inv_wb"]
    kin = (vxk, lr * q + (k["lr_wb"] * td * vx - vy) * k["inv_relax"], q + (k["inv_wb"] * td * vx - r) * k["inv_relax"])
    wk = 1.0 - w
    out = [ie(w == 1.0, ie(linear, dl, dp), ie(w == 0.0, dk, w * ie(linear, dl, dp) + wk * dk))
           for dl, dp, dk in zip(lin, pac, kin, strict=True)]
    return xd, yd, r, out[0], out[1], out[2], dd


def rk4_function() -> ca.Function:
    """One RK4 sub-step of the plant as a CasADi function.

    Returns
    -------
    casadi.Function
        ``vpbo_rk4(z, p) -> x_next``: ``z = [x, y, psi, vx, vy, r, delta, v_cmd, delta_cmd, h]``
        (10,), the state, the clipped command held over the sub-step and its length ``h`` [s];
        ``p`` (len(CONSTANT_NAMES),) the constants; ``x_next`` (7,) the state after the sub-step,
        before the steering clip (as the Python step computes it).
    """
    z = ca.SX.sym("z", 10)
    p = ca.SX.sym("p", len(CONSTANT_NAMES))
    k = {name: p[i] for i, name in enumerate(CONSTANT_NAMES)}
    x, y, psi, vx, vy, r, d, vc, ds, h = (z[i] for i in range(10))
    bl = k["blend_low"]
    hh = 0.5 * h
    h6 = h / 6.0
    a1, b1, c1, d1, e1, f1, g1 = _rhs(k, psi, vx, vy, r, d, vc, ds, bl)
    a2, b2, c2, d2, e2, f2, g2 = _rhs(k, psi + hh * c1, vx + hh * d1, vy + hh * e1, r + hh * f1, d + hh * g1, vc,
                                      ds, bl)
    a3, b3, c3, d3, e3, f3, g3 = _rhs(k, psi + hh * c2, vx + hh * d2, vy + hh * e2, r + hh * f2, d + hh * g2, vc,
                                      ds, bl)
    a4, b4, c4, d4, e4, f4, g4 = _rhs(k, psi + h * c3, vx + h * d3, vy + h * e3, r + h * f3, d + h * g3, vc, ds, bl)
    new = [
        x + h6 * (a1 + 2.0 * (a2 + a3) + a4), y + h6 * (b1 + 2.0 * (b2 + b3) + b4),
        psi + h6 * (c1 + 2.0 * (c2 + c3) + c4), vx + h6 * (d1 + 2.0 * (d2 + d3) + d4),
        vy + h6 * (e1 + 2.0 * (e2 + e3) + e4), r + h6 * (f1 + 2.0 * (f2 + f3) + f4),
        d + h6 * (g1 + 2.0 * (g2 + g3) + g4),
    ]
    return ca.Function("vpbo_rk4", [z, p], [ca.vertcat(*new)])


def _source() -> str:
    """C source of :func:`rk4_function` with the entry ``vpbo_sim_rk4(z, p, out)`` (work arrays on the stack)."""
    fn = rk4_function()
    cg = ca.CodeGenerator(_SOURCE, {"casadi_real": "double", "casadi_int": "long long int"})
    cg.add(fn)
    return cg.dump() + f"""
CASADI_SYMBOL_EXPORT int vpbo_sim_rk4(const double* z, const double* p, double* out) {{
  const casadi_real* arg[2];
  casadi_real* res[1];
  casadi_real w[{max(fn.sz_w(), 1)}];
  casadi_int iw[{max(fn.sz_iw(), 1)}];
  arg[0] = z; arg[1] = p; res[0] = out;
  return vpbo_rk4(arg, res, iw, w, 0);
}}
"""


def _entry_ok(entry: Path, key: str, secret: bytes) -> bool:
    """Whether ``entry`` is a trusted build of ``key``: ours, not writable by others, the HMAC right."""
    lib, manifest = entry / LIBRARY, entry / _MANIFEST
    if any(_untrusted(path, kind) is not None for path, kind in ((entry, "dir"), (lib, "file"), (manifest, "file"))):
        return False
    try:
        data = json.loads(manifest.read_text(encoding="utf-8")[:10_000])
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and data.get("key") == key and data.get("hmac") == _sha256(lib, secret)


def _build(source: str, compiler: str, root: Path) -> Path:
    """The library of ``source`` in the cache ``root``, compiled unless a trusted entry exists."""
    root = _secure_root(root)
    secret = _checksum_key(root)
    digest = hashlib.sha256()
    for part in (source, _casadi_version(), _compiler_id(compiler), " ".join(CFLAGS), sys.platform):
        digest.update(part.encode())
        digest.update(b"\0")
    key = digest.hexdigest()[:24]
    entry = root / f"{_ENTRY_PREFIX}{key}"
    if _entry_ok(entry, key, secret):
        return entry / LIBRARY
    with build_lock(root, f"{_ENTRY_PREFIX}{key}"):  # one compile; the others wait and use it
        if _entry_ok(entry, key, secret):
            return entry / LIBRARY
        tmp = Path(tempfile.mkdtemp(prefix=f".build-{_ENTRY_PREFIX}{key}-", dir=root))
        try:
            (tmp / _SOURCE).write_text(source)
            cmd = [compiler, *CFLAGS, _SOURCE, "-o", LIBRARY, "-lm"]
            res = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True)
            if res.returncode != 0:
                raise CompileError(f"compiling the simulator's step failed ({' '.join(cmd)}): "
                                   f"{res.stderr.strip()[:500]}")
            os.chmod(tmp / LIBRARY, 0o700)
            (tmp / _MANIFEST).write_text(json.dumps({"key": key, "hmac": _sha256(tmp / LIBRARY, secret),
                                                     "compiler": _compiler_id(compiler), "flags": list(CFLAGS)}))
            if os.path.lexists(entry) and not _entry_ok(entry, key, secret):
                shutil.rmtree(entry, ignore_errors=True)  # a damaged or foreign entry: replaced
            try:
                os.rename(tmp, entry)
            except OSError:
                if not _entry_ok(entry, key, secret):  # published by another process meanwhile, or not at all
                    raise
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    if not _entry_ok(entry, key, secret):
        raise CompileError(f"{entry}: the simulator's step failed its check after the build; not loaded")
    return entry / LIBRARY


class Rk4Step:
    """The compiled RK4 sub-step, loaded from its library.

    Parameters
    ----------
    path
        The library (:data:`LIBRARY` of a checked cache entry).
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        """The library's path."""
        self._lib = ctypes.CDLL(str(path))
        fn = self._lib.vpbo_sim_rk4
        fn.argtypes = [ctypes.POINTER(ctypes.c_double)] * 3
        fn.restype = ctypes.c_int
        self._fn = fn

    def bind(self, constants: Mapping[str, float]) -> Callable[[tuple[float, ...]], list[float]]:
        """The sub-step of one plant: ``step((x, y, psi, vx, vy, r, delta, v_cmd, delta_cmd, h))``
        returns the state after it, a list of 7 floats.

        The bound step owns its buffers: one simulator's, used by one thread at a time (ctypes
        releases the GIL during the call, so two threads must not share one bound step).

        Parameters
        ----------
        constants
            :func:`~vpbo.sim.dynamics.rhs_constants` of the plant.
        """
        par = (ctypes.c_double * len(CONSTANT_NAMES))(*(float(constants[n]) for n in CONSTANT_NAMES))
        zin = (ctypes.c_double * 10)()
        out = (ctypes.c_double * 7)()
        fn = self._fn

        def step(z: tuple[float, ...]) -> list[float]:
            zin[:] = z  # type: ignore[call-overload]  # (the stubs name lists; any sequence of floats does)
            fn(zin, par, out)
            return out[:]

        return step


@functools.lru_cache(maxsize=4)
def _load(root: str, compiler: str | None) -> Rk4Step | None:
    if compiler is None:
        warnings.warn("no C compiler found (set CC or install gcc); the simulator runs its Python step, "
                      "the same results, slower", CompilerMissingWarning, stacklevel=3)
        return None
    try:
        return Rk4Step(_build(_source(), compiler, Path(root)))
    except (CompileError, OSError) as exc:
        warnings.warn(f"the simulator's compiled step is not available ({exc}); it runs its Python step, "
                      "the same results, slower", CompilerMissingWarning, stacklevel=3)
        return None


def load_rk4() -> Rk4Step | None:
    """The compiled sub-step from the cache (built there on first use), or ``None`` with a warning
    when no C compiler is found or the build fails; loaded once per process, cache and compiler."""
    return _load(str(cache_dir()), find_compiler())
