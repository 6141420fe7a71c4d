"""The sample outputs of the user guide, produced by running the commands they show.

Each sample is a command line of :data:`SAMPLES`; in ``docs/guide.md`` its
output is the ``text`` block after a ``<!-- sample: NAME -->`` marker, whose
first line is the command (``$ vpbo ...``) and whose other lines are what the
command printed on stdout. The commands run one after the other in one
scratch directory (so a later sample can use an earlier one's files, and the
paths they print are relative), in this process. Regenerate the blocks with
``python -m vpbo.cli.samples docs/guide.md``; ``--check`` compares instead
and exits with status 1 when a block is stale. The comparison masks the
numbers that measure time on this machine (:func:`normalized`): the
computation-time columns of the race table and the timing lines of the
tuning summary. A sample whose figures follow the path of a search
(:attr:`Sample.path_dependent`: a tune, and what races its result) is
compared by its lines' labels only, each line up to its first digit: the
last bits of the floating-point kernels differ between processors, a
Bayesian optimization amplifies them, and its figures are those of one
machine.
"""

from __future__ import annotations

import os
import re
import shlex
import sys
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

__all__ = ["SAMPLES", "Sample", "blocks", "normalized", "render", "replace_blocks"]


@dataclass(frozen=True)
class Sample:
    """One sample: its marker name and the command line it shows.

    Attributes
    ----------
    name
        The name in ``<!-- sample: NAME -->``.
    command
        The command line, starting with ``vpbo``.
    path_dependent
        Whether its figures follow the path of a search, which differs in
        the last bits between processors: then the comparison keeps each
        line only up to its first digit (:func:`normalized`).
    """

    name: str
    command: str
    path_dependent: bool = False


SAMPLES: tuple[Sample, ...] = (
    Sample("race", "vpbo race --track four_corners --laps 25 --plot"),
    Sample("tune", "vpbo tune four_corners --iterations 20 --seed 0 --out tune-short", path_dependent=True),
    Sample("race-tuned", "vpbo race --params tune-short/best.json --laps 25", path_dependent=True),
)
"""The guide's samples, in the order they run."""

REGENERATE = "python -m vpbo.cli.samples docs/guide.md"
"""The command that rewrites the guide's sample blocks."""

_TIMING_COLUMNS = ("mean CT [ms]", "std CT [ms]")
_TIMING_LINES = ("compile time ", "median evaluation ", "wall time ")
_MARKER = re.compile(r"^<!--\s*sample:\s*([\w-]+)\s*-->\s*$")


@contextmanager
def _inside(directory: Path) -> Iterator[None]:
    before = os.getcwd()
    os.chdir(directory)
    try:
        yield
    finally:
        os.chdir(before)


def render(samples: Sequence[Sample] = SAMPLES, directory: str | os.PathLike[str] | None = None) -> dict[str, str]:
    """Run the samples' commands in ``directory`` (a new scratch directory if ``None``) and return their blocks.

    Returns
    -------
    dict
        Sample name → block text: ``$ COMMAND`` and the lines the command
        printed on stdout.

    Raises
    ------
    RuntimeError
        A command that exits with a status other than 0.
    """
    from click.testing import CliRunner

    from vpbo import cli

    cli._register()
    out: dict[str, str] = {}
    with tempfile.TemporaryDirectory(prefix="vpbo-samples-") as scratch:
        where = Path(directory) if directory is not None else Path(scratch)
        with _inside(where):
            for sample in samples:
                argv = shlex.split(sample.command)
                result = CliRunner().invoke(cli.cli, argv[1:])
                if result.exit_code != 0:
                    raise RuntimeError(f"{sample.command}: exit status {result.exit_code}\n{result.output}"
                                       f"{result.exception!r}")
                out[sample.name] = f"$ {sample.command}\n{result.stdout}"
    return out


def blocks(text: str) -> dict[str, tuple[int, int]]:
    """The sample blocks of a page: name → (first line, end line) of the block's body (0-based, end exclusive)."""
    lines = text.splitlines()
    found: dict[str, tuple[int, int]] = {}
    for i, line in enumerate(lines):
        m = _MARKER.match(line)
        if m is None:
            continue
        if i + 1 >= len(lines) or not lines[i + 1].startswith("```"):
            raise ValueError(f"line {i + 1}: the sample marker {m.group(1)!r} is not followed by a code block")
        end = next((j for j in range(i + 2, len(lines)) if lines[j].startswith("```")), None)
        if end is None:
            raise ValueError(f"line {i + 2}: the code block of sample {m.group(1)!r} is not closed")
        found[m.group(1)] = (i + 2, end)
    return found


def replace_blocks(text: str, rendered: dict[str, str]) -> str:
    """``text`` with the body of each sample block replaced by its rendered text."""
    lines = text.splitlines()
    for _name, (start, end) in sorted(blocks(text).items(), key=lambda kv: -kv[1][0]):
        if _name in rendered:
            lines[start:end] = rendered[_name].rstrip("\n").splitlines()
    return "\n".join(lines) + ("\n" if text.endswith("\n") else "")


def normalized(block: str, path_dependent: bool = False) -> list[str]:
    """A block's lines with the machine-dependent timings masked (``#``), for comparison.

    Table rows are split into cells at runs of two or more spaces; the cells
    under the computation-time headings become ``#``. In the tuning summary's
    compile-time, median-evaluation and wall-time lines every number becomes
    ``#``. With ``path_dependent`` each line is kept only up to its first
    digit (its label).
    """
    out: list[str] = []
    masked: list[int] = []
    for line in block.rstrip("\n").splitlines():
        cells = re.split(r"\s{2,}", line.strip())
        if any(c in cells for c in _TIMING_COLUMNS):
            masked = [i for i, c in enumerate(cells) if c in _TIMING_COLUMNS]
        elif masked and len(cells) > max(masked):
            cells = ["#" if i in masked else c for i, c in enumerate(cells)]
        else:
            masked = []
        text = " | ".join(cells)
        if line.startswith(_TIMING_LINES):
            text = re.sub(r"\d+(\.\d+)?", "#", text)
        if path_dependent:
            text = re.split(r"\d", text, maxsplit=1)[0].rstrip(" |")
        out.append(text)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m vpbo.cli.samples [--check] GUIDE``: rewrite (or check) the sample blocks of GUIDE."""
    args = list(sys.argv[1:] if argv is None else argv)
    check = "--check" in args
    paths = [a for a in args if a != "--check"]
    if len(paths) != 1:
        print(f"usage: {REGENERATE} [--check]", file=sys.stderr)
        return 2
    page = Path(paths[0])
    text = page.read_text(encoding="utf-8")
    known = blocks(text)
    missing = [s.name for s in SAMPLES if s.name not in known]
    if missing:
        print(f"{page}: no sample block {', '.join(missing)}", file=sys.stderr)
        return 2
    rendered = render()
    if check:
        lines = text.splitlines()
        varies = {s.name: s.path_dependent for s in SAMPLES}
        stale = [name for name, (a, b) in known.items()
                 if name in rendered and normalized("\n".join(lines[a:b]), varies[name])
                 != normalized(rendered[name], varies[name])]
        for name in stale:
            print(f"{page}: sample {name!r} is stale; regenerate with `{REGENERATE}`", file=sys.stderr)
        return 1 if stale else 0
    page.write_text(replace_blocks(text, rendered), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
