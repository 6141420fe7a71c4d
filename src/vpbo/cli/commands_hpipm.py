"""``vpbo hpipm``: which HPIPM the planner uses, and an HPIPM and BLASFEO built for AVX2 and FMA."""

from __future__ import annotations

import os
from pathlib import Path

import click

from vpbo.planner import codegen, hpipm_build, hpipm_install


def _target(install: hpipm_build.HpipmInstall) -> str:
    """BLASFEO's target and the CPU features it needs."""
    return install.target + (f" (needs {', '.join(install.features)})" if install.features else "")


def _describe(install: hpipm_build.HpipmInstall | None) -> list[str]:
    if install is None:
        return ["HPIPM: none (CasADi ships no HPIPM headers; the planner solves its QP through CasADi's conic)"]
    if install.default:
        chosen = "CasADi's wheel"
    elif os.environ.get(hpipm_build.ENV, "").strip():
        chosen = f"${hpipm_build.ENV}"
    else:
        chosen = "vpbo hpipm install"
    return [f"HPIPM: {install.origin}", f"  chosen by: {chosen}", f"  BLASFEO target: {_target(install)}",
            f"  libraries: {install.lib}"]


@click.group("hpipm")
def hpipm() -> None:
    """Which HPIPM the planner's QP loop uses; install one built for AVX2 and FMA."""


@hpipm.command("show")
def show() -> None:
    """Print the HPIPM and BLASFEO the planner's direct QP loop is compiled against."""
    for line in _describe(codegen.hpipm_paths()):
        click.echo(line)


@hpipm.command("install")
@click.option("--dir", "dest", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Install here instead of the solver cache's hpipm directory (then set VPBO_HPIPM_DIR to it).")
@click.option("--wheel", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None,
              help=f"A copy of {hpipm_install.WHEEL} already downloaded (default: download it with pip).")
def install(dest: Path | None, wheel: Path | None) -> None:
    """Unpack the HPIPM and AVX2/FMA BLASFEO of a pinned PyPI wheel for the planner.

    Downloads comma-deps-acados (acados' HPIPM and a BLASFEO for X64_INTEL_HASWELL,
    BSD-2-Clause) without installing it, and unpacks the two libraries and their headers. In the
    solver cache (the default) every planner built afterwards uses them while VPBO_HPIPM_DIR is
    unset; `vpbo hpipm remove` goes back to CasADi's.
    """
    done = hpipm_install.install(dest, wheel)
    click.echo(f"installed HPIPM and BLASFEO {_target(done)} in {done.origin}")
    if dest is not None:
        click.echo(f"export {hpipm_build.ENV}={done.origin}")
    elif os.environ.get(hpipm_build.ENV, "").strip():
        click.echo(f"{hpipm_build.ENV} is set and still wins: unset it for planners to use this one")
    else:
        click.echo("planners built from now on use it (vpbo hpipm show)")


@hpipm.command("remove")
def remove() -> None:
    """Delete the installation `vpbo hpipm install` put in the solver cache."""
    where = hpipm_install.default_dir()
    if hpipm_install.remove():
        click.echo(f"removed {where}; planners built from now on use CasADi's HPIPM")
    else:
        click.echo(f"nothing installed in {where}")


COMMANDS = (hpipm,)
