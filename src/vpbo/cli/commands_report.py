"""``vpbo report``: one self-contained HTML page of a tuning run or of a race."""

from __future__ import annotations

from pathlib import Path

import click

from vpbo._outputs import check_outputs, record_outputs
from vpbo.cli.outputs import force_option
from vpbo.cli.progress import Progress, quiet_option

COMMANDS: list[click.Command] = []
"""CLI commands (registered by :mod:`vpbo.cli`)."""


@click.command("report")
@click.argument("run_dir", type=click.Path(file_okay=False))
@click.option("--out", "out_path", type=click.Path(dir_okay=False), default=None,
              help="HTML file to write (default: RUN_DIR/report.html).")
@force_option
@quiet_option
def report(run_dir: str, out_path: str | None, force: bool, quiet: bool) -> None:
    """Write an HTML report of RUN_DIR, a `vpbo tune` directory or a `vpbo race --out` directory.

    One file, figures embedded, viewable without network access. For a
    tuning run: settings and versions, θ of the best, validated and shipped
    parameters, convergence, parameter importance, slice and
    parallel-coordinate plots, failure reasons over the iterations, the
    validation races and every evaluation. For a race: the Table II row,
    the lap table and the race figures. An existing file that is not an
    earlier report of vpbo is replaced only with --force.
    """
    from vpbo.export import check_output_directory
    from vpbo.viz.report import report_for_dir, report_kind

    kind = report_kind(run_dir)
    target = Path(out_path) if out_path else Path(run_dir) / "report.html"
    check_output_directory(target.parent)
    check_outputs([target], force=force)
    with Progress(quiet).step(f"report of the {kind} in {run_dir}"):
        page = report_for_dir(run_dir)
        path = page.save(target)
    record_outputs([path])
    click.echo(f"report: {path}")


COMMANDS.append(report)
