"""The user guide cannot go stale: its sample outputs are what the commands print, and its Python snippets run
as scripts."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from vpbo.cli.samples import REGENERATE, SAMPLES, blocks, normalized, render, replace_blocks

ROOT = Path(__file__).resolve().parent.parent
GUIDE = ROOT / "docs" / "guide.md"


def _python_blocks(text: str) -> list[tuple[int, str]]:
    out = []
    for m in re.finditer(r"^```python\n(.*?)^```", text, flags=re.S | re.M):
        out.append((text[: m.start()].count("\n") + 2, m.group(1)))
    return out


def test_every_sample_has_its_block_headed_by_its_command() -> None:
    text = GUIDE.read_text(encoding="utf-8")
    found = blocks(text)
    lines = text.splitlines()
    assert [s.name for s in SAMPLES] == [n for n in found if n in {s.name for s in SAMPLES}]
    for sample in SAMPLES:
        start, end = found[sample.name]
        assert lines[start] == f"$ {sample.command}", sample.name
        assert end - start >= 3, f"sample {sample.name!r} is empty; regenerate with `{REGENERATE}`"


def test_normalized_masks_timings_only() -> None:
    block = """$ vpbo race
method  lap time [s]  laps   mean CT [ms]  std CT [ms]  std ax [m/s2]
limits  7.845         -      -             -            -
vpmpcc  8.579         25/25  0.514         0.120        3.591
fallbacks: 0
compile time           0.00 s of 8.1 s evaluation time (0.00 %)
best J                 9.5620 (iteration 19)
"""
    assert normalized(block) == [
        "$ vpbo race",
        "method | lap time [s] | laps | mean CT [ms] | std CT [ms] | std ax [m/s2]",
        "limits | 7.845 | - | # | # | -",
        "vpmpcc | 8.579 | 25/25 | # | # | 3.591",
        "fallbacks: 0",
        "compile time | # s of # s evaluation time (# %)",
        "best J | 9.5620 (iteration 19)",
    ]
    other = block.replace("0.514", "0.987").replace("8.1 s", "11.4 s")
    assert normalized(other) == normalized(block)
    assert normalized(block.replace("8.579", "8.580")) != normalized(block)
    assert normalized(block.replace("9.5620", "9.6107")) != normalized(block)


def test_a_path_dependent_sample_is_compared_by_its_line_labels() -> None:
    block = """$ vpbo tune four_corners --iterations 20 --seed 0
vpmpcc on four_corners, objective ofr: 20 evaluations, 18 successful (failed: spin 2)
best J                 1.9091 (iteration 20)
"""
    other = block.replace("18 successful (failed: spin 2)", "17 successful (failed: spin 2, stall 1)").replace(
        "1.9091 (iteration 20)", "1.9688 (iteration 16)")
    assert normalized(block, path_dependent=True) == normalized(other, path_dependent=True) == [
        "$ vpbo tune four_corners --iterations", "vpmpcc on four_corners, objective ofr:", "best J"]
    assert normalized(block, path_dependent=True) != normalized(block.replace("best J", "best K"), True)
    assert normalized(block, path_dependent=True) != normalized(block + "report  x\n", True)
    assert normalized(block) != normalized(other)


def test_replace_blocks_rewrites_only_the_bodies() -> None:
    text = "a\n<!-- sample: x -->\n```text\nold\n```\nb\n"
    assert replace_blocks(text, {"x": "$ vpbo x\nnew 1\nnew 2\n"}) == (
        "a\n<!-- sample: x -->\n```text\n$ vpbo x\nnew 1\nnew 2\n```\nb\n")
    with pytest.raises(ValueError, match="not followed by a code block"):
        blocks("<!-- sample: y -->\ntext\n")


@pytest.mark.slow
def test_guide_samples_are_what_the_commands_print(tmp_path: Path) -> None:
    text = GUIDE.read_text(encoding="utf-8")
    lines = text.splitlines()
    rendered = render(directory=tmp_path)
    assert (tmp_path / "tune-short" / "report.html").is_file() and (tmp_path / "race_out" / "speed.png").is_file()
    varies = {s.name: s.path_dependent for s in SAMPLES}
    for name, (start, end) in blocks(text).items():
        shown = "\n".join(lines[start:end])
        assert normalized(shown, varies[name]) == normalized(rendered[name], varies[name]), (
            f"docs/guide.md: sample {name!r} is stale; regenerate with `{REGENERATE}`")


def test_guide_python_snippets_parse_and_guard_worker_pools() -> None:
    snippets = _python_blocks(GUIDE.read_text(encoding="utf-8"))
    assert len(snippets) >= 3
    for line, code in snippets:
        tree = ast.parse(code, filename=f"docs/guide.md:{line}")
        pools = [n for n in ast.walk(tree) if isinstance(n, ast.keyword) and n.arg in ("workers", "executor")]
        if pools:
            guarded = any(isinstance(n, ast.If) and "__main__" in ast.unparse(n.test) for n in tree.body)
            assert guarded, f"docs/guide.md:{line}: a tuning run with worker processes needs " \
                            "`if __name__ == \"__main__\":` to run as a script"


def test_guide_as_printed_snippet_runs_as_a_script(tmp_path: Path) -> None:
    """The eq. (6)-as-printed snippet, saved as a file and run: it leaves four_corners on the first lap."""
    import runpy

    code = next(c for _, c in _python_blocks(GUIDE.read_text(encoding="utf-8")) if "as_printed=True" in c)
    path = tmp_path / "as_printed.py"
    path.write_text(code + "\nRESULT = log\n", encoding="utf-8")
    log = runpy.run_path(str(path), run_name="__main__")["RESULT"]
    assert log.completed_laps == 0 and log.laps[0].failure is not None
