"""The documentation stays true to the code.

* ``docs/cli.md`` is the reference rendered from the click commands.
* Every relative link in ``README.md`` and ``docs/*.md`` points to an existing
  file (and, for a link into a markdown file, to an existing heading).
* Every ``vpbo ...`` command line in a shell code block of those files names
  an existing command and parses with its options. A line whose comment
  contains the word ``placeholder`` is not checked.
* The example files in ``docs/formats.md`` marked ``<!-- check: KIND -->``
  load with the loader of their kind.
"""

from __future__ import annotations

import re
import shlex
import unicodedata
from pathlib import Path

import click
import pytest

from vpbo import cli
from vpbo.cli.reference import REGENERATE, render_reference

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
PAGES = sorted([ROOT / "README.md", *DOCS.glob("*.md")])
SHELL_LANGS = {"", "bash", "sh", "shell", "console"}

_FENCE = re.compile(r"^\s*(```+|~~~+)\s*([\w+-]*)")
_LINK = re.compile(r"!?\[(?:[^\]\\]|\\.)*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_INLINE_CODE = re.compile(r"`+[^`]*`+")
_CHECK = re.compile(r"<!--\s*check:\s*([\w-]+)\s*-->")


def _registered() -> click.Group:
    cli._register()
    return cli.cli


def _blocks(text: str) -> list[tuple[str, int, list[str], str | None]]:
    """Fenced code blocks: ``(language, first line number, lines, check marker before it)``."""
    out: list[tuple[str, int, list[str], str | None]] = []
    lines = text.splitlines()
    i = 0
    marker: str | None = None
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if m is None:
            found = _CHECK.search(lines[i])
            if found:
                marker = found.group(1)
            elif lines[i].strip():
                marker = None
            i += 1
            continue
        fence, lang = m.group(1), m.group(2).lower()
        start = i + 1
        j = start
        while j < len(lines) and not lines[j].strip().startswith(fence):
            j += 1
        out.append((lang, start + 1, lines[start:j], marker))
        marker = None
        i = j + 1
    return out


def _prose(text: str) -> str:
    """The text outside code blocks and inline code spans."""
    kept: list[str] = []
    inside: str | None = None
    for line in text.splitlines():
        m = _FENCE.match(line)
        if inside is None and m:
            inside = m.group(1)
            continue
        if inside is not None:
            if line.strip().startswith(inside):
                inside = None
            continue
        kept.append(_INLINE_CODE.sub("", line))
    return "\n".join(kept)


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading."""
    text = re.sub(r"`|\*|_(?=\W)|(?<=\W)_", "", heading.strip().lower())
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", text)
    kept = "".join(ch for ch in text if ch in " -_" or unicodedata.category(ch)[0] in "LN")
    return kept.replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    anchors: set[str] = set()
    seen: dict[str, int] = {}
    for line in _prose(path.read_text(encoding="utf-8")).splitlines():
        m = re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)
        if not m:
            continue
        slug = _slug(m.group(1))
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        anchors.add(slug if n == 0 else f"{slug}-{n}")
    return anchors


def _links() -> list[tuple[Path, str]]:
    out = []
    for page in PAGES:
        for m in _LINK.finditer(_prose(page.read_text(encoding="utf-8"))):
            out.append((page, m.group(1)))
    return out


def _command_lines() -> list[tuple[str, list[str]]]:
    """``(where, argv after 'vpbo')`` of every vpbo command in the shell blocks."""
    out = []
    for page in PAGES:
        for lang, first, lines, _ in _blocks(page.read_text(encoding="utf-8")):
            if lang not in SHELL_LANGS:
                continue
            joined: list[tuple[int, str]] = []
            buf, buf_start = "", first
            for n, line in enumerate(lines, start=first):
                if not buf:
                    buf_start = n
                if line.rstrip().endswith("\\"):
                    buf += line.rstrip()[:-1] + " "
                    continue
                joined.append((buf_start, buf + line))
                buf = ""
            for n, line in joined:
                if re.search(r"#.*\bplaceholder\b", line):
                    continue
                text = re.sub(r"^\s*\$\s+", "", line)
                lex = shlex.shlex(text, posix=True, punctuation_chars=True)
                lex.whitespace_split = True
                tokens = list(lex)
                segment: list[str] = []
                for tok in [*tokens, ";"]:
                    if tok and set(tok) <= set("&|;<>()"):
                        if segment and segment[-1].isdigit() and tok.startswith(">"):
                            segment.pop()
                        while segment and re.match(r"^[A-Za-z_]\w*=", segment[0]):
                            segment.pop(0)
                        if segment and segment[0] == "vpbo":
                            out.append((f"{page.relative_to(ROOT)}:{n}", segment[1:]))
                        segment = []
                    else:
                        segment.append(tok)
    return out


def _parse(group: click.Group, args: list[str]) -> None:
    """Resolve the command path of ``args`` and parse its options (nothing is run)."""
    cmd: click.Command = group
    ctx = click.Context(group, info_name="vpbo")
    rest = list(args)
    while isinstance(cmd, click.Group) and rest and not rest[0].startswith("-"):
        sub = cmd.get_command(ctx, rest[0])
        if sub is None:
            raise click.UsageError(f"no such command {ctx.command_path} {rest[0]}")
        ctx = click.Context(sub, info_name=rest.pop(0), parent=ctx)
        cmd = sub
    try:
        cmd.make_context(ctx.info_name, rest, parent=ctx.parent)
    except click.exceptions.Exit:
        pass


# --------------------------------------------------------------------- tests


def test_cli_reference_is_current() -> None:
    expected = render_reference(_registered())
    actual = (DOCS / "cli.md").read_text(encoding="utf-8")
    assert actual == expected, f"docs/cli.md is out of date with the click commands; regenerate it with `{REGENERATE}`"


def test_reference_lists_every_command_and_option() -> None:
    group = _registered()
    text = render_reference(group)
    ctx = click.Context(group, info_name="vpbo")
    for name in group.list_commands(ctx):
        command = group.get_command(ctx, name)
        assert command is not None
        assert f"vpbo {name}" in text
        for param in command.params:
            if isinstance(param, click.Option):
                assert f"`{param.opts[0]}`" in text


def test_pages_exist() -> None:
    for name in ("index.md", "guide.md", "formats.md", "cli.md", "paper.md"):
        assert (DOCS / name).is_file(), name


@pytest.mark.parametrize(("page", "target"), _links(), ids=lambda v: str(v) if isinstance(v, str) else v.name)
def test_relative_link_resolves(page: Path, target: str) -> None:
    if re.match(r"^[a-z][a-z0-9+.-]*:", target):
        return
    path_part, _, fragment = target.partition("#")
    dest = page if not path_part else (page.parent / path_part).resolve()
    assert dest.exists(), f"{page.relative_to(ROOT)}: link to missing {target}"
    if fragment and dest.suffix == ".md":
        assert fragment in _anchors(dest), f"{page.relative_to(ROOT)}: no heading #{fragment} in {dest.name}"


def test_docs_show_commands() -> None:
    assert len(_command_lines()) >= 10


@pytest.mark.parametrize(("where", "args"), _command_lines(), ids=lambda v: v if isinstance(v, str) else " ".join(v))
def test_command_line_parses(where: str, args: list[str]) -> None:
    try:
        _parse(_registered(), args)
    except click.UsageError as exc:
        pytest.fail(f"{where}: vpbo {' '.join(args)}: {exc.format_message()}")


def _examples() -> list[tuple[str, str, str]]:
    out = []
    for page in PAGES:
        for _lang, first, lines, marker in _blocks(page.read_text(encoding="utf-8")):
            if marker is not None:
                out.append((f"{page.relative_to(ROOT)}:{first}", marker, "\n".join(lines) + "\n"))
    return out


def test_formats_has_checked_examples() -> None:
    kinds = {kind for _, kind, _ in _examples()}
    assert {"track-yaml", "track-csv", "vehicle-yaml", "tuning-config", "params-json"} <= kinds


@pytest.mark.parametrize(("where", "kind", "body"), _examples(), ids=lambda v: v if isinstance(v, str) else "")
def test_example_file_loads(where: str, kind: str, body: str, tmp_path: Path) -> None:
    from vpbo.planner.theta import ParamsFile
    from vpbo.track import Track
    from vpbo.tuning import TuningSettings
    from vpbo.vehicle import VehicleParams

    suffix = {"track-csv": ".csv", "params-json": ".json"}.get(kind, ".yaml")
    path = tmp_path / f"example{suffix}"
    path.write_text(body, encoding="utf-8")
    loaders = {
        "track-yaml": Track.from_file,
        "track-csv": Track.from_file,
        "vehicle-yaml": VehicleParams.from_yaml,
        "tuning-config": TuningSettings.from_yaml,
        "params-json": ParamsFile.load,
    }
    assert kind in loaders, f"{where}: unknown check kind {kind!r}"
    loaded = loaders[kind](path)
    if kind == "tuning-config":
        from vpbo.race import make_setup
        from vpbo.track import load_track
        from vpbo.tuning import TuningProblem

        TuningProblem.from_settings(make_setup(load_track("four_corners"), "vpmpcc"), loaded)


def _field_sets() -> list[tuple[str, list[str]]]:
    from dataclasses import fields

    from vpbo.bo import Dimension, OptimizerConfig
    from vpbo.objective import ObjectiveConfig
    from vpbo.race import LOG_FIELDS, LapResult, RaceLog
    from vpbo.sim import SimConfig
    from vpbo.tuning import EvaluationRecord, LapScore, LapSettings, RaceSettings, TuningSettings
    from vpbo.tuning.scenario import OpponentScenario
    from vpbo.vehicle import VehicleParams

    dataclasses = (VehicleParams, ObjectiveConfig, OptimizerConfig, Dimension, SimConfig, LapSettings,
                   RaceSettings, TuningSettings, EvaluationRecord, LapScore, LapResult, OpponentScenario)
    out = [(cls.__name__, [f.name for f in fields(cls)]) for cls in dataclasses]
    out.append(("LOG_FIELDS", list(LOG_FIELDS)))
    log = RaceLog("c", "t", 1.0, __import__("numpy").zeros((0, len(LOG_FIELDS))), ())
    out.append(("RaceLog.summary", list(log.summary())))
    return out


@pytest.mark.parametrize(("what", "names"), _field_sets(), ids=lambda v: v if isinstance(v, str) else "")
def test_formats_document_every_field(what: str, names: list[str]) -> None:
    text = (DOCS / "formats.md").read_text(encoding="utf-8")
    missing = [n for n in names if f"`{n}`" not in text and f"`{n}." not in text]
    assert not missing, f"docs/formats.md does not describe {what} field(s) {', '.join(missing)}"


def _defaults() -> dict[str, object]:
    from dataclasses import fields

    from vpbo.bo import OptimizerConfig
    from vpbo.planner import PlannerSpec
    from vpbo.race import SetupOptions
    from vpbo.sim import SimConfig
    from vpbo.tuning import LapSettings, RaceSettings

    out: dict[str, object] = {}
    for cls in (OptimizerConfig, SimConfig, LapSettings, RaceSettings, PlannerSpec, SetupOptions):
        for f in fields(cls):
            out[f.name] = getattr(cls(), f.name)
    return out


def test_stated_defaults_match_the_code() -> None:
    """``X μ g (`SetupOptions.name`)`` and ``(`name` = X`` in the docs state the current defaults."""
    defaults = _defaults()
    checked = 0
    for page in PAGES:
        text = page.read_text(encoding="utf-8")
        found = [(m.group(2), m.group(1)) for m in re.finditer(
            r"(\d+(?:\.\d+)?)\s*μ\s*g\s*\(`SetupOptions\.(\w+)`", text)]
        found += [(m.group(1), m.group(2)) for m in re.finditer(
            r"`(?:PlannerSpec\.|SetupOptions\.|SimConfig\.|OptimizerConfig\.)?(\w+)`\s*=\s*(-?\d+(?:\.\d+)?)(?![\d.]|\s*μ)",
            text)]
        for name, value in found:
            if name not in defaults:
                continue
            checked += 1
            assert float(value) == pytest.approx(float(defaults[name])), (
                f"{page.relative_to(ROOT)}: states {name} = {value}, the code's default is {defaults[name]}")
    assert checked >= 5
