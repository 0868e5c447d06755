"""Every command against bad input and corrupted folders.

Each case must exit non-zero with one line on stderr, no traceback, and leave every file
that was there before byte for byte as it was. The cases are a table: a bad value for
every option of every command (by its type), unknown and valueless options, and the
commands that read folders pointed at corrupted run and sweep folders. They run
in-process through `emorl.cli.main`, with a few real subprocesses for what only a real
process shows (the printed line, a closed pipe).
"""

import hashlib
import json
import shutil
import subprocess
import sys
import typing
from pathlib import Path

import pytest

from emorl.cli import ReportOptions, main
from emorl.experiments import folders
from emorl.experiments.config import RunConfig, field_paths, replace
from emorl.experiments.run import run
from emorl.experiments.sweep import SweepConfig, sweep
from emorl.viewer.cli import ViewOptions
from emorl.world.fidelity import FidelityOptions

NEVER = "never"
"""A folder no case may create."""

QUICK = ["--quick", "--quick-duration", "0.1", "--no-figures", "--no-progress"]
"""Keeps a run short should a bad value ever be accepted (the case then fails, fast)."""


def bad_values(kind: typing.Any) -> list[str]:
    """Values no option of this type may accept."""
    if kind is bool:
        return []  # a flag takes no value; `--flag=maybe` is a case of its own
    if kind is int:
        return ["1.5", "abc"]
    if kind is float:
        return ["nan", "-inf", "abc"]
    if typing.get_origin(kind) is typing.Literal:
        return ["bogus"]
    if typing.get_origin(kind) is tuple:
        args = typing.get_args(kind)
        return ["abc"] if args and args[0] is not str else []
    return []


def option_cases() -> list[tuple[str, list[str], str]]:
    """(command, argv, the option the error must name) for every typed option."""
    cases = []
    for command, cls, extra in (
        ("run", RunConfig, ["--out", NEVER, *QUICK]),
        ("sweep", SweepConfig, ["--out", NEVER, "--grid", "duration=0.1", "--no-progress"]),
        ("view", ViewOptions, [NEVER, "--export", f"{NEVER}.html"]),
        ("fidelity", FidelityOptions, ["--out", NEVER]),
        ("report", ReportOptions, [NEVER]),
    ):
        for path, kind in field_paths(cls).items():
            option = "--" + path.replace("_", "-")
            if path in ("out",) and command in ("run", "sweep", "fidelity"):
                continue
            values = bad_values(kind)
            if kind is bool:
                cases.append((command, [*extra, f"{option}=maybe"], f"{option} is a flag"))
            cases += [(command, [*extra, option, value], option) for value in values]
        cases.append((command, [*extra, "--bogus"], "--bogus"))
    cases.append(("run", ["--out", NEVER, *QUICK, "--seed"], "--seed"))
    cases.append(("report", [NEVER, "--out"], "--out"))
    cases.append(("sweep", ["--out", NEVER, "--grid", "seed=5,6"], "seed"))
    cases.append(
        ("sweep", ["--out", NEVER, "--set", "out=elsewhere", "--grid", "duration=1"], "out")
    )
    return cases


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> Path:
    """A folder holding a finished run, a finished sweep, corrupted copies of both, and a
    user's own files; every case runs in it and must leave it as it was."""
    root = tmp_path_factory.mktemp("fuzz")
    run(replace(RunConfig(), {"quick": True, "quick_duration": 2.0, "progress": False,
                              "figures": False, "out": str(root / "run")}))  # fmt: skip
    sweep(SweepConfig(out=str(root / "sweep"), grid=("mind.controller.selection=random,arbiter",),
                      set=("duration=2", "record=false", "figures=false"), seeds=1,
                      backend="serial", progress=False))  # fmt: skip
    (root / "mine").mkdir()
    (root / "mine" / "notes.txt").write_text("a user's notes")
    (root / "notes.html").write_text("a user's page")

    def corrupt_run(name: str, file: str, content: bytes | None) -> None:
        shutil.copytree(root / "run", root / name)
        if content is None:
            (root / name / file).unlink()
        else:
            (root / name / file).write_bytes(content)

    rollout = (root / "run" / folders.ROLLOUT_FILE).read_bytes()
    corrupt_run("truncated-rollout", folders.ROLLOUT_FILE, rollout[: len(rollout) // 2])
    corrupt_run("missing-rollout", folders.ROLLOUT_FILE, None)
    corrupt_run("bad-config", folders.CONFIG_FILE, b"{")
    config = json.loads((root / "run" / folders.CONFIG_FILE).read_text())
    edited = json.dumps({**config, "task": {}}).encode()
    corrupt_run("edited-config", folders.CONFIG_FILE, edited)
    corrupt_run("bad-model", folders.MODEL_FILE, b"garbage")
    corrupt_run("bad-status", folders.STATUS_FILE, b'{"state": 5}')
    corrupt_run("unreadable-status", folders.STATUS_FILE, b"\x00\xff")

    def corrupt_sweep(name: str, content: bytes) -> None:
        shutil.copytree(root / "sweep", root / name)
        (root / name / folders.SWEEP_FILE).write_bytes(content)

    spec = json.loads((root / "sweep" / folders.SWEEP_FILE).read_text())
    corrupt_sweep("sweep-not-json", b"[")
    corrupt_sweep(
        "sweep-no-trials", json.dumps({k: v for k, v in spec.items() if k != "trials"}).encode()
    )
    corrupt_sweep("sweep-trials-text", json.dumps({**spec, "trials": "all"}).encode())
    escaping = [{**trial, "folder": "../../elsewhere"} for trial in spec["trials"]]
    corrupt_sweep("sweep-escaping", json.dumps({**spec, "trials": escaping}).encode())
    return root


def folder_cases() -> list[tuple[str, list[str], str]]:
    """(command, argv, a word the error must contain) over corrupted and foreign folders."""
    cases = []
    for name in ("truncated-rollout", "missing-rollout", "bad-config", "edited-config",
                 "bad-model", "bad-status", "unreadable-status", "mine"):  # fmt: skip
        cases.append(("view", [name, "--export", f"{name}.html"], name))
        if name != "bad-model":  # figures need no model
            cases.append(("figures", [name], name))
        cases.append(("report", [name], name))
    for name in ("sweep-not-json", "sweep-no-trials", "sweep-trials-text", "sweep-escaping"):
        cases.append(("report", [name], name))
        cases.append(("view", [name, "--export", f"{name}.html"], name))
        cases.append(("figures", [name], name))
        cases.append(("sweep", ["--out", name, "--grid", "duration=1"], name))
    cases += [
        ("view", ["run", "--export", "notes.html"], "notes.html"),
        ("view", ["run", "--export", "mine"], "mine"),
        ("run", ["--out", "run", *QUICK], "run"),
        ("run", ["--out", "sweep", "--overwrite", *QUICK], "sweep"),
        ("run", ["--out", "mine", "--overwrite", *QUICK], "mine"),
        ("sweep", ["--out", "run", "--grid", "duration=1"], "run"),
        ("sweep", ["--out", "mine", "--grid", "duration=1"], "mine"),
        ("sweep", ["--out", "sweep", "--grid", "duration=1,2"], "sweep"),
        ("report", ["sweep", "--data", "sweep/sweep.json"], "sweep.json"),
        ("report", ["sweep", "--data", "mine/notes.txt"], "notes.txt"),
        ("report", ["sweep", "--out", "mine/notes.txt"], "notes.txt"),
        ("sweep", ["--out", "mine/notes.txt", "--grid", "duration=1"], "notes.txt"),
        ("fidelity", ["--out", "notes.html"], "notes.html"),
        ("fidelity", ["--model", "mine/notes.txt", "--out", NEVER], "notes.txt"),
        ("run", ["--out", NEVER, "--task.model", "mine/notes.txt", *QUICK], "notes.txt"),
    ]
    return cases


def snapshot(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else ""
        for p in sorted(root.rglob("*"))
    }


@pytest.mark.parametrize(
    "command, argv, names",
    option_cases() + folder_cases(),
    ids=lambda value: " ".join(value) if isinstance(value, list) else str(value),
)
def test_bad_input_is_one_line_and_changes_nothing(
    world, monkeypatch, capsys, command, argv, names
):
    monkeypatch.chdir(world)
    before = snapshot(world)
    with pytest.raises(SystemExit) as stop:
        main([command, *argv])
    code = stop.value.code
    assert code not in (0, None), f"accepted: emorl {command} {' '.join(argv)}"
    printed = capsys.readouterr()
    message = code if isinstance(code, str) else printed.err
    assert isinstance(code, str) and printed.err == "", (code, printed.err)
    assert len(message.strip().splitlines()) == 1, message
    assert "Traceback" not in message and message.startswith(f"emorl {command}: "), message
    assert names in message, f"{message!r} does not name {names!r}"
    assert snapshot(world) == before, "a refused command changed the folder"
    assert not (world / NEVER).exists()


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "--seed", "abc"],
        ["sweep", "--grid", "duration=abc"],
        ["view", "truncated-rollout", "--export", "out.html"],
        ["report", "sweep-escaping"],
        ["bogus"],
    ],
    ids=" ".join,
)
def test_a_real_process_prints_one_line(world, argv):
    before = snapshot(world)
    result = subprocess.run(
        [sys.executable, "-m", "emorl.cli", *argv],
        capture_output=True, text=True, timeout=120, cwd=world,
    )  # fmt: skip
    assert result.returncode != 0
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert result.stdout == ""
    assert snapshot(world) == before


def test_help_into_a_closed_pipe_is_quiet(world):
    result = subprocess.run(
        f"{sys.executable} -m emorl.cli run --help | head -1",
        shell=True, capture_output=True, text=True, timeout=120, cwd=world,
    )  # fmt: skip
    assert result.stdout.startswith("usage: emorl run")
    assert "Traceback" not in result.stderr and "BrokenPipe" not in result.stderr
