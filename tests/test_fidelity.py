"""`emorl fidelity`: the table, one figure per curve, the exit status, bad input in one line.

The command runs once, in-process, for the whole module; the rows themselves are asserted
one by one in tests/test_world.py.
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import pytest

from emorl import cli
from emorl.world import fidelity

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
HEADER = "check | simulated | reference | tolerance | pass"


def _fidelity(*args: str) -> tuple[int | str | None, str]:
    """Run `emorl fidelity ARGS` in-process: its exit code (or message) and its output."""
    output = io.StringIO()
    with (
        contextlib.redirect_stdout(output),
        contextlib.redirect_stderr(output),
        pytest.raises(SystemExit) as stop,
    ):
        cli.main(["fidelity", *args])
    return stop.value.code, output.getvalue()


@pytest.fixture(scope="module")
def command(tmp_path_factory) -> tuple[Path, int | str | None, str]:
    out = tmp_path_factory.mktemp("fidelity") / "figures"
    code, output = _fidelity("--out", str(out))
    return out, code, output


def _table_rows(output: str) -> list[str]:
    lines = output.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(HEADER.split(" |")[0]))
    rows = []
    for line in lines[start + 2 :]:
        if not line.strip():
            break
        rows.append(line)
    return rows


def test_prints_every_row_of_the_table(command):
    _, _, output = command
    assert " | ".join(part.strip() for part in output.splitlines()[0].split("|")) == HEADER
    assert len(_table_rows(output)) == len(fidelity.table())
    assert "sources:" in output


def test_exit_status_is_1_exactly_when_a_row_misses(command):
    _, code, output = command
    misses = [row for row in _table_rows(output) if row.rstrip().endswith("| NO")]
    assert code == (1 if misses else 0)
    passed = len(fidelity.table()) - len(misses)
    assert f"{passed}/{len(fidelity.table())} checks pass" in output


def test_writes_one_png_per_curve(command):
    out, _, _ = command
    expected = {f"{curve.key}.png" for curve in fidelity.CURVES}
    assert {path.name for path in out.iterdir()} == expected
    for path in out.iterdir():
        assert path.read_bytes()[: len(PNG_MAGIC)] == PNG_MAGIC


def _one_line_error(code: int | str | None, *parts: str) -> None:
    assert isinstance(code, str), f"expected a one-line error, got exit code {code!r}"
    assert "\n" not in code and code.startswith("emorl fidelity: ")
    for part in parts:
        assert part in code


def test_missing_model_is_one_line(tmp_path):
    missing = tmp_path / "nowhere.xml"
    code, _ = _fidelity("--model", str(missing), "--out", str(tmp_path / "figures"))
    _one_line_error(code, str(missing))
    assert not (tmp_path / "figures").exists()


def test_malformed_model_is_one_line(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><geom type='box'</worldbody>")
    code, _ = _fidelity("--model", str(bad), "--out", str(tmp_path / "figures"))
    _one_line_error(code, str(bad), "malformed")


def test_out_naming_an_existing_file_is_refused(tmp_path):
    taken = tmp_path / "fidelity"
    taken.write_text("not a folder")
    code, output = _fidelity("--out", str(taken))
    _one_line_error(code, "--out", str(taken))
    assert taken.read_text() == "not a folder"
    assert HEADER not in output  # refused before anything ran
