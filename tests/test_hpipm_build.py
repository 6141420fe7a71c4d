"""Which HPIPM the direct QP loop links: CasADi's, or the installation ``$VPBO_HPIPM_DIR`` names.

The tests with a real second installation need one built for this machine:
``vpbo hpipm install --dir DIR`` and ``VPBO_TEST_HPIPM_DIR=DIR`` (``.ci/run``
does both); without it they skip.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from vpbo import cli
from vpbo.errors import ConfigError
from vpbo.planner import codegen, hpipm_build

TARGET_H = """#ifndef TARGET_{target}
#define TARGET_{target}
#endif
#ifndef TARGET_NEED_FEATURE_{feature}
#define TARGET_NEED_FEATURE_{feature} 1
#endif
#ifndef TARGET_NEED_FEATURE_SSE3
/* #undef TARGET_NEED_FEATURE_SSE3 */
#endif
"""
DIM_NEW = "void d_ocp_qp_dim_set_all(int *nx, int *nu, int *nbx, int *nbu, int *ng, int *nsbx, int *nsbu, " \
          "int *nsg, struct d_ocp_qp_dim *dim);\n"
DIM_OLD = "void d_ocp_qp_dim_set_all(int *nx, int *nu, int *nbx, int *nbu, int *ng, int *ns, " \
          "struct d_ocp_qp_dim *dim);\n"


def _fake_install(root: Path, *, target: str = "X64_INTEL_HASWELL", feature: str = "FMA",
                  dim: str = DIM_NEW, libs: bool = True) -> Path:
    """An install in acados' layout with the headers the checks read and empty library files."""
    blasfeo, hpipm = root / "include" / "blasfeo" / "include", root / "include" / "hpipm" / "include"
    blasfeo.mkdir(parents=True)
    hpipm.mkdir(parents=True)
    (blasfeo / "blasfeo_target.h").write_text(TARGET_H.format(target=target, feature=feature))
    (hpipm / "hpipm_d_ocp_qp_ipm.h").write_text("/* ipm */\n")
    (hpipm / "hpipm_d_ocp_qp_dim.h").write_text(dim)
    if libs:
        (root / "lib").mkdir()
        for name in ("libhpipm.so", "libblasfeo.so"):
            (root / "lib" / name).write_bytes(b"\x7fELF" + name.encode())
    return root


def _cpu_has(flag: str) -> bool:
    return flag in (hpipm_build.cpu_flags() or set())


@pytest.mark.skipif(not _cpu_has("fma"), reason="needs a CPU with FMA")
def test_an_acados_layout_is_read_from_its_headers(tmp_path) -> None:
    install = hpipm_build.from_directory(_fake_install(tmp_path))
    assert install.target == "X64_INTEL_HASWELL"
    assert install.features == ("FMA",)  # SSE3 is #undef'd
    assert install.dim_nsbx
    assert install.lib == (tmp_path / "lib").resolve()
    assert set(install.includes) == {tmp_path / "include" / "hpipm" / "include",
                                     tmp_path / "include" / "blasfeo" / "include"}
    flags = install.flags()
    assert "-DVPBO_HPIPM_NSBX" in flags and f"-Wl,-rpath,{install.lib}" in flags
    # BLASFEO stays a direct dependency so that HPIPM finds it through the planner library's rpath
    assert flags.index("-Wl,--no-as-needed") < flags.index("-lblasfeo") < flags.index("-Wl,--as-needed")
    assert len(install.fingerprint()) == 64


def test_an_older_hpipm_interface_is_recognised(tmp_path) -> None:
    install = hpipm_build.from_directory(_generic(tmp_path))
    assert install.target == "GENERIC" and install.features == ()
    assert not install.dim_nsbx and "-DVPBO_HPIPM_NSBX" not in install.flags()


def _generic(root: Path) -> Path:
    path = _fake_install(root, target="GENERIC", feature="NONE", dim=DIM_OLD)
    target = path / "include" / "blasfeo" / "include" / "blasfeo_target.h"
    target.write_text(target.read_text().replace("#define TARGET_NEED_FEATURE_NONE 1", ""))
    return path


def test_the_fingerprint_changes_with_the_libraries(tmp_path) -> None:
    install = hpipm_build.from_directory(_generic(tmp_path))
    before = install.fingerprint()
    (tmp_path / "lib" / "libblasfeo.so").write_bytes(b"\x7fELF rebuilt")
    assert install.fingerprint() != before


@pytest.mark.parametrize(
    "make, phrase",
    [
        (lambda p: p / "missing", "not a directory"),
        (lambda p: p, "no hpipm_d_ocp_qp_ipm.h"),
        (lambda p: _fake_install(p, libs=False), "no libhpipm and libblasfeo"),
        (lambda p: _fake_install(p, target="ARMV8A_APPLE_M1", feature="NEONv2"), "this CPU lacks NEONv2"),
    ],
    ids=["missing", "empty", "no libraries", "wrong CPU"],
)
def test_a_bad_installation_is_one_config_error(tmp_path, make, phrase: str) -> None:
    if phrase.endswith("NEONv2") and (_cpu_has("asimd") or not Path("/proc/cpuinfo").exists()):
        pytest.skip("this CPU has NEONv2, or its features cannot be read")
    root = make(tmp_path)
    with pytest.raises(ConfigError, match=phrase) as err:
        hpipm_build.from_directory(root)
    assert f"VPBO_HPIPM_DIR={root}" in str(err.value)


def test_the_default_is_casadis_with_the_flags_of_earlier_releases(monkeypatch) -> None:
    monkeypatch.delenv(hpipm_build.ENV, raising=False)
    install = codegen.hpipm_paths()
    if install is None:
        pytest.skip("this CasADi ships no HPIPM")
    lib = install.lib
    assert install.default and install.target == "GENERIC"
    assert install.flags() == (f"-I{lib / 'include'}", f"-L{lib}", f"-Wl,-rpath,{lib}", "-lhpipm", "-lblasfeo")
    assert install.fingerprint() == ""


def test_race_with_a_bad_hpipm_dir_is_one_line_and_keeps_earlier_files(tmp_path) -> None:
    cli._register()
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("earlier result")
    env = {hpipm_build.ENV: str(tmp_path / "nowhere")}
    res = CliRunner(env=env).invoke(cli.cli, ["race", "--laps", "1", "--out", str(out)])
    assert res.exit_code == 2, res.output
    errors = [line for line in res.output.splitlines() if "error" in line.lower()]
    assert len(errors) == 1 and errors[0].startswith("vpbo: error: VPBO_HPIPM_DIR=")
    assert "not a directory" in errors[0] and "Traceback" not in res.output
    assert (out / "keep.txt").read_text() == "earlier result"


# ------------------------------------------------------------- a real second installation
FAST = os.environ.get("VPBO_TEST_HPIPM_DIR", "")


def _fast_install() -> hpipm_build.HpipmInstall:
    if not FAST or not Path(FAST).is_dir():
        pytest.skip("no second HPIPM installation (VPBO_TEST_HPIPM_DIR; vpbo hpipm install --dir DIR)")
    try:
        return hpipm_build.from_directory(Path(FAST))
    except ConfigError as exc:
        pytest.skip(str(exc))


SOLVE = r"""
import json, sys
from pathlib import Path
import numpy as np
from vpbo.errors import ConfigError
from vpbo.planner import codegen, hpipm_build
from vpbo.planner.solver import QpSolver

data = np.load(sys.argv[1])
funcs = codegen.load_stage_functions("vpmpcc", True, model="dynamic", root=Path(sys.argv[3]))
bounds = (data["lbu"], data["ubu"])
solver = QpSolver(funcs, int(data["n"]), bounds, max_iter=1)
out = {}
for i in range(int(data["count"])):
    r = solver.backend.solve(data["x0"][i], data["X"][i], data["U"][i], data["P"][i], data["q"], 1, 1e-9)
    out[f"X{i}"], out[f"U{i}"], out[f"info{i}"] = r.X, r.U, np.array([r.status, r.ipm_iterations])
np.savez(sys.argv[2], **out)
try:
    QpSolver(funcs, int(data["n"]), bounds, interface="casadi")
    conflict = ""
except ConfigError as exc:
    conflict = str(exc)
maps = Path("/proc/self/maps").read_text()
mapped = sorted({line.split()[-1] for line in maps.splitlines() if "libhpipm" in line or "libblasfeo" in line})
print(json.dumps({"direct_qp": funcs.direct_qp, "interface": solver.interface, "conflict": conflict,
                  "mapped": mapped}))
"""


@pytest.mark.codegen
def test_the_planner_built_against_another_hpipm_solves_the_same_qps(tmp_path) -> None:
    """Linked against a second HPIPM and BLASFEO, the direct loop solves the dynamic model's QPs
    (11 states, 6 inputs, N = 20, one after the other in one solver) with the planner's HPIPM
    settings as against CasADi's: HPIPM converges (status 0) in as many interior-point iterations,
    and the plans agree to 1e-8, the rounding of a BLASFEO with other kernels (FMA). The process maps
    that installation's libraries alone, and CasADi's HPIPM interface then refuses to start in it
    instead of binding to the wrong HPIPM."""
    from test_planner import RADIUS, VehicleParams, _bounds, _perturbed_problems, _q
    from vpbo.planner import dynamics
    from vpbo.planner.solver import QpSolver

    fast = _fast_install()
    funcs = codegen.load_stage_functions("vpmpcc", True, model="dynamic")
    assert funcs.direct_qp
    lay, n = funcs.layout, 20
    q = np.concatenate([_q(lay), dynamics.dynamic_params(VehicleParams())])
    base = 4 + lay.n_in
    problems = []
    for _, X, U, P in _perturbed_problems(lay, n, 6):
        X[base] += U[0, 0]
        X[base + 2] += U[0, 0] / RADIUS
        X[base + 3] += U[1, 0]
        problems.append((X[:, 0].copy(), X, U, P))
    lbu, ubu = _bounds(lay)
    np.savez(tmp_path / "qps.npz", n=n, count=len(problems), q=q, lbu=lbu, ubu=ubu,
             **{k: np.stack([p[i] for p in problems]) for i, k in enumerate(("x0", "X", "U", "P"))})
    env = {**os.environ, hpipm_build.ENV: FAST}
    res = subprocess.run([sys.executable, "-c", SOLVE, str(tmp_path / "qps.npz"), str(tmp_path / "fast.npz"),
                          str(tmp_path / "cache")], env=env, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    report = json.loads(res.stdout.strip().splitlines()[-1])
    assert report["direct_qp"] and report["interface"] == "direct"
    assert "cannot be loaded twice" in report["conflict"]
    assert report["mapped"] and all(Path(m).resolve().parent == fast.lib for m in report["mapped"])
    got = np.load(tmp_path / "fast.npz")
    direct = QpSolver(funcs, n, (lbu, ubu), max_iter=1)
    for i, (x0, X, U, P) in enumerate(problems):
        ref = direct.backend.solve(x0, X, U, P, q, 1, 1e-9)
        assert ref.status == 0 and list(got[f"info{i}"]) == [0, ref.ipm_iterations]
        np.testing.assert_allclose(got[f"X{i}"], ref.X, rtol=0, atol=1e-8)
        np.testing.assert_allclose(got[f"U{i}"], ref.U, rtol=0, atol=1e-8)


@pytest.mark.codegen
def test_another_hpipm_is_refused_in_a_process_that_maps_casadis(monkeypatch, tmp_path) -> None:
    """After a planner linked against CasADi's HPIPM, one built against a second installation is
    compiled but not loaded: one ConfigError instead of a library that binds to the wrong HPIPM."""
    fast = _fast_install()
    codegen.load_stage_functions("mpcc", True)  # CasADi's HPIPM is mapped now
    if fast.lib in hpipm_build.loaded_hpipm():
        pytest.skip("this process already maps the second installation")
    monkeypatch.setenv(hpipm_build.ENV, FAST)
    with pytest.raises(ConfigError, match="cannot be loaded twice"):
        codegen.load_stage_functions("mpcc", True, root=tmp_path)


def test_the_records_name_the_hpipm(monkeypatch, tmp_path) -> None:
    """Race and tuning records carry ``versions["hpipm"]``: CasADi's with its target, or the named one."""
    from vpbo.tuning import package_versions

    monkeypatch.delenv(hpipm_build.ENV, raising=False)
    if hpipm_build.casadi_install() is not None:
        assert package_versions()["hpipm"] == f"casadi ({hpipm_build.casadi_install().target})"
    monkeypatch.setenv(hpipm_build.ENV, str(_generic(tmp_path)))
    assert package_versions()["hpipm"] == f"{tmp_path} (GENERIC)"
    monkeypatch.setenv(hpipm_build.ENV, str(tmp_path / "nowhere"))
    assert package_versions()["hpipm"].startswith("unusable: VPBO_HPIPM_DIR=")
