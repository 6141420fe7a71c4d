"""The one atomic writer (``vpbo._config.atomic_write_files``) and vpbo's YAML numbers."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from vpbo import _config
from vpbo._config import atomic_write, atomic_write_files, atomic_write_text, parse_yaml


def _umask() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return umask


def test_group_is_written_and_keeps_the_usual_mode(tmp_path: Path) -> None:
    a, b = tmp_path / "a.json", tmp_path / "b.csv"
    atomic_write_files([(a, lambda fh: fh.write("{}\n")), (b, lambda fh: fh.write("x,y\r\n1,2\r\n"))], text=True)
    assert a.read_bytes() == b"{}\n"
    assert b.read_bytes() == b"x,y\r\n1,2\r\n"  # no newline translation
    assert a.stat().st_mode & 0o777 == 0o666 & ~_umask()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "b.csv"]


def test_explicit_permissions_and_binary(tmp_path: Path) -> None:
    p = tmp_path / "sub" / "f.bin"
    atomic_write(p, lambda fh: fh.write(b"\x00\x01"), permissions=0o600)
    assert p.read_bytes() == b"\x00\x01" and p.stat().st_mode & 0o777 == 0o600


def test_failure_in_the_group_leaves_every_destination_as_it_was(tmp_path: Path) -> None:
    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    a.write_text("old a")
    b.write_text("old b")

    def broken(fh: object) -> None:
        raise RuntimeError("disk on fire")

    with pytest.raises(RuntimeError, match="disk on fire"):
        atomic_write_files([(a, lambda fh: fh.write("new a")), (b, broken)], text=True)
    assert a.read_text() == "old a" and b.read_text() == "old b"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.txt"]


def test_os_error_names_the_destination(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def full(fd: int) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(_config.os, "fsync", full)
    with pytest.raises(OSError) as info:
        atomic_write_text(tmp_path / "x.txt", "data")
    assert info.value.filename == str(tmp_path / "x.txt")
    assert list(tmp_path.iterdir()) == []


def test_temporary_names_are_unique(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Two writers of one file never share a temporary file (a fixed name would let them collide)."""
    seen: list[str] = []
    real = _config.tempfile.mkstemp

    def spy(*args: object, **kwargs: object) -> tuple[int, str]:
        fd, name = real(*args, **kwargs)  # type: ignore[call-overload]
        seen.append(name)
        return fd, name

    monkeypatch.setattr(_config.tempfile, "mkstemp", spy)
    target = tmp_path / "log.csv"
    atomic_write_files([(target, lambda fh: fh.write("1"))], text=True)
    atomic_write_files([(target, lambda fh: fh.write("2"))], text=True)
    assert len(set(seen)) == 2 and all(Path(n).parent == tmp_path for n in seen)
    assert all(Path(n).name.startswith(".log.csv.") for n in seen)
    assert target.read_text() == "2"


@pytest.mark.parametrize(
    ("text", "value"),
    [("1e3", 1000.0), ("1E-5", 1e-5), (".5e2", 50.0), ("-2e+3", -2000.0), ("+3E2", 300.0), ("1.e5", 1e5),
     ("1.0e+308", 1e308), ("2.5", 2.5), ("12", 12)],
)
def test_yaml_numbers_with_exponents_are_numbers(text: str, value: float) -> None:
    got = parse_yaml(f"mass: {text}\n", "v.yaml")["mass"]
    assert got == value and type(got) is type(value)


@pytest.mark.parametrize("text", ["1e", "e3", "1e3x", "'1e3'", "0x1e3"])
def test_yaml_text_that_is_no_exponent_number_stays_as_it_was(text: str) -> None:
    got = parse_yaml(f"mass: {text}\n", "v.yaml")["mass"]
    assert not isinstance(got, float)


def test_yaml_numbers_do_not_change_pyyaml_itself() -> None:
    import yaml

    assert yaml.safe_load("a: 1e3") == {"a": "1e3"}
