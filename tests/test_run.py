"""`emorl run`: the run folder, determinism, crash safety and bad input."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from emorl.cli import main
from emorl.experiments import folders, kernels, records
from emorl.experiments.config import RunConfig, from_dict, replace, to_dict
from emorl.experiments.run import run
from emorl.options import parse

ROBOT_MOVES_M = 0.05
"""Metres a robot under any behaviour covers in 10 s (a still one covers none)."""

QUICK = {"quick": True, "quick_duration": 10.0, "progress": False, "chunk_rows": 100}


def quick_run(tmp_path, name, **changes):
    return run(replace(RunConfig(), {**QUICK, "out": str(tmp_path / name), **changes}))


def test_quick_run_writes_a_complete_run_folder(tmp_path):
    folder = quick_run(tmp_path, "run")
    for name in ("config.json", "metadata.json", "status.json", "summary.json", "model.xml"):
        assert (folder / name).is_file(), name
    assert records.read_status(folder)["state"] == "finished"
    table = records.load_rollout(folder)
    assert table.num_rows == 500  # 10 s at 20 ms
    for column in (
        "time",
        "x",
        "y",
        "heading",
        "command_0",
        "ir_7",
        "light_0",
        "energy",
        "sensation_pain",
        "feeling_hunger",
        "hormone_pain",
        "emotion_fear",
        "dominant",
        "behaviour",
        "decision",
        "reward",
        "q_seek",
        "lamp_lit_2",
    ):
        assert column in table.column_names, column
    summary = json.loads((folder / "summary.json").read_text())
    for key in (
        "deaths_per_hour",
        "mean_energy",
        "collisions_per_hour",
        "switches_per_hour",
        "time_per_emotion",
        "eaten_per_hour",
        "decisions_per_hour",
        "learning_curve",
    ):
        assert key in summary, key
    assert abs(sum(summary["time_per_emotion"].values()) - 1.0) < 1e-9
    metadata = json.loads((folder / "metadata.json").read_text())
    assert len(metadata["model_sha256"]) == 64 and metadata["seed"] == 0
    assert metadata["numeric_kernels"] == kernels.fingerprint()
    for name in ("energy_emotions.png", "behaviour_timeline.png", "learning_curve.png"):
        assert (folder / "figures" / name).stat().st_size > 1000
    config = json.loads((folder / "config.json").read_text())
    assert config["mind"]["controller"]["reward"] == "emotion"


def test_same_config_and_seed_give_the_same_parquet_bytes(tmp_path):
    a = quick_run(tmp_path, "a", figures=False)
    b = quick_run(tmp_path, "b", figures=False)
    c = quick_run(tmp_path, "c", figures=False, seed=1)
    data = (a / "rollout.parquet").read_bytes()
    assert data == (b / "rollout.parquet").read_bytes()
    assert data != (c / "rollout.parquet").read_bytes()


def test_an_existing_folder_is_never_overwritten_unless_asked(tmp_path):
    folder = quick_run(tmp_path, "run", figures=False)
    before = (folder / "rollout.parquet").read_bytes()
    with pytest.raises(records.RunFolderError, match="already exists"):
        quick_run(tmp_path, "run", figures=False)
    assert (folder / "rollout.parquet").read_bytes() == before
    quick_run(tmp_path, "run", figures=False, overwrite=True, seed=3)
    assert (folder / "rollout.parquet").read_bytes() != before


def test_a_killed_run_leaves_a_readable_rollout_and_says_it_did_not_finish(tmp_path):
    folder = tmp_path / "killed"
    command = [
        sys.executable,
        "-m",
        "emorl.cli",
        "run",
        "--out",
        str(folder),
        "--duration",
        "600",
        "--chunk-rows",
        "50",
        "--no-progress",
    ]
    child = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 60
        while time.time() < deadline:
            status = folder / folders.STATUS_FILE
            if status.exists() and records.read_status(folder).get("rows", 0) >= 100:
                break
            time.sleep(0.2)
        else:
            pytest.fail("the run wrote no rows in 60 s")
    finally:
        os.kill(child.pid, signal.SIGKILL)
        child.wait()
    assert not records.run_is_finished(folder)
    status = records.read_status(folder)
    assert status["state"] == "running" and status["pid"] == child.pid
    # The status names its writer, so every reader can tell it was killed.
    assert not records.writer_alive(status)
    assert records.describe_state(status).startswith(f"stopped: its process ({child.pid})")
    assert records.writer_alive(records.read_status(folder) | records.writer())  # this one
    table = records.load_rollout(folder)
    assert table.num_rows >= 100 and table.num_rows % 50 == 0
    assert table.column("step").to_pylist() == list(range(table.num_rows))


@pytest.mark.parametrize(
    "args, message",
    [
        (["--bogus", "1"], "unknown option --bogus"),
        (["--set", "duration=1"], "unknown option --set; emorl run takes it as --duration 1"),
        (["--seeds", "3"], "unknown option --seeds; --seeds is an option of emorl sweep"),
        (["--mind.emotions.biases", "1", "x"], "biases '1 x': give numbers separated by spaces"),
        (["--reward", "x"], "did you mean --mind.controller.reward"),
        (["--mind.controller.reward", "foo"], "choose one of emotion, sensation"),
        (["--mind.controller.trigger", "sometimes"], "choose one of emotion, interval, step"),
        (["--seed", "abc"], "--seed 'abc' is not an integer"),
        (["--duration", "-5"], "--duration -5.0: must be a finite number of seconds > 0"),
        (["--duration", "inf"], "--duration inf: must be a finite number"),
        (["--duration", "1e308"], "control steps; give fewer seconds"),
        (["--duration", "1e-9"], "shorter than one control step (0.02 s)"),
        (["--task.spawn-rays", "0"], "--task.spawn-rays 0: need at least 1 direction"),
        (["--task.model", "missing.xml"], "missing.xml: file not found"),
        (["--task.model", "."], ".: is a folder"),
        (["--task.eating-threshold", "2"], "a light level, in [0, 1]"),
        (["--mind.controller.actions", '[[1, "x"]]'], "each action is a (left, right) pair"),
        (["--mind.controller.actions", "[[1, 2, 3]]"], "each action is a (left, right) pair"),
        (["--mind.controller.actions", "[[NaN, 1]]"], "each action is a (left, right) pair"),
        (["--mind.controller.actions", "[[2, 1]]"], "fractions of full speed in [-1, 1]"),
        (
            ["--mind.controller.min-duration", "10", "--mind.controller.max-duration", "1"],
            "must fit in its longest",
        ),
    ],
)
def test_bad_options_get_one_line_errors(tmp_path, args, message):
    out = tmp_path / "never"
    with pytest.raises(SystemExit) as stop:
        main(["run", "--out", str(out), *args])
    text = str(stop.value.code)
    assert len(text.splitlines()) == 1 and message in text, text
    assert not out.exists()


def test_a_run_too_big_for_memory_fails_in_one_line_and_says_so_in_its_folder(tmp_path):
    out = tmp_path / "huge"
    with pytest.raises(SystemExit) as stop:
        main(["run", "--out", str(out), "--no-figures", "--no-progress",
              "--mind.learner.replay-size", "10000000000"])  # fmt: skip
    text = str(stop.value.code)
    assert len(text.splitlines()) == 1, text
    assert "out of memory: mind.learner.replay_size = 10000000000" in text, text
    assert records.read_status(out)["state"] == folders.STATE_FAILED


def test_the_command_line_prints_the_error_on_one_line_of_stderr(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "emorl.cli", "run", "--mind.controller.reward", "x"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert result.returncode == 1
    assert result.stderr.strip() == (
        "emorl run: --mind.controller.reward 'x': choose one of emotion, sensation"
        " (emorl run --help lists the options)"
    )


def test_every_config_field_is_an_option():
    config = parse(
        RunConfig,
        [
            "--mind.learner.temperature",
            "0.3",
            "--no-record",
            "--task.light_model",
            "khepera-simulator",
            "--mind.controller.actions",
            "[[1, 1], [0.5, -0.5]]",
        ],
        prog="emorl run",
        default=RunConfig(),
    )
    assert config.mind.learner.temperature == 0.3 and config.record is False
    assert config.task.light_model == "khepera-simulator"
    assert config.mind.controller.actions == ((1.0, 1.0), (0.5, -0.5))


def test_a_trial_that_blows_up_fails_alone_and_its_companions_go_on(tmp_path):
    """A learner that diverges stops its own trial with a one-line error; the trials beside
    it in the batch finish, bit for bit as they would alone."""
    from emorl.experiments.run import run_batch

    base = {**QUICK, "figures": False}
    calm = replace(RunConfig(), base)
    wild = replace(RunConfig(), {**base, "seed": 1, "mind.learner.learning_rate": 1e150})
    alone = quick_run(tmp_path, "alone", figures=False)
    folders = [tmp_path / "batch-0", tmp_path / "batch-1", tmp_path / "batch-2"]
    errors = run_batch([calm, wild, calm], folders)
    assert errors[0] is None and errors[2] is None
    assert "Q values stopped being finite" in errors[1] and "learning_rate" in errors[1]
    status = records.read_status(folders[1])
    assert status["state"] == "failed" and status["error"] == errors[1]
    assert 0 < status["rows"] < 500 and not (folders[1] / "summary.json").exists()
    for folder in (folders[0], folders[2]):
        assert (folder / "rollout.parquet").read_bytes() == (alone / "rollout.parquet").read_bytes()
        assert (folder / "summary.json").read_bytes() == (alone / "summary.json").read_bytes()


def test_a_run_is_marked_finished_only_after_its_summary_and_figures(tmp_path, monkeypatch):
    """A run that dies while drawing its figures must not say finished: resume reruns it."""
    import emorl.experiments.figures as figures

    def crash(folder, rows):
        raise RuntimeError("killed while drawing")

    monkeypatch.setattr(figures, "render", crash)
    out = tmp_path / "run"
    changes = {"quick": True, "quick_duration": 2.0, "progress": False, "out": str(out)}
    with pytest.raises(RuntimeError, match="killed while drawing"):
        run(replace(RunConfig(), changes))
    assert (out / folders.SUMMARY_FILE).is_file()
    assert records.read_status(out)["state"] != folders.STATE_FINISHED
    run(replace(RunConfig(), {**changes, "figures": False, "overwrite": True}))
    assert records.read_status(out)["state"] == folders.STATE_FINISHED


def test_overwrite_replaces_a_run_only_once_the_new_one_has_finished(tmp_path):
    """A failed --overwrite leaves the old run exactly as it was; a finished one replaces
    it; neither leaves a hidden sibling behind."""
    out = tmp_path / "run"
    base = {"quick": True, "quick_duration": 2.0, "progress": False, "figures": False,
            "out": str(out)}  # fmt: skip
    run(replace(RunConfig(), base))
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    with pytest.raises(SystemExit) as stop:
        main(["run", "--quick", "--quick-duration", "2", "--no-progress", "--no-figures",
              "--out", str(out), "--overwrite", "--task.spawn-margin", "10"])  # fmt: skip
    assert "lower task.spawn_margin" in str(stop.value.code)
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before
    run(replace(RunConfig(), {**base, "seed": 3, "overwrite": True}))
    assert records.read_json(out / folders.CONFIG_FILE)["seed"] == 3
    assert records.read_status(out)["state"] == folders.STATE_FINISHED
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "kill"])
def test_ctrl_c_stops_a_run_cleanly_with_a_partial_summary(tmp_path, stop):
    """Ctrl-C, and `kill` alike (which once left the status at "running"), stop a run with
    one line, its rows kept and a partial summary."""
    folder = tmp_path / "interrupted"
    command = [sys.executable, "-m", "emorl.cli", "run", "--out", str(folder), "--duration",
               "600", "--chunk-rows", "50", "--no-progress", "--no-figures"]  # fmt: skip
    # A shell's background jobs inherit SIGINT ignored (CI may run us so): give the child
    # the default, as a terminal's Ctrl-C would find it.
    child = subprocess.Popen(
        command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    deadline = time.time() + 60
    while time.time() < deadline:
        if (folder / folders.STATUS_FILE).exists() and records.read_status(folder)["rows"] >= 100:
            break
        time.sleep(0.2)
    else:
        child.kill()
        pytest.fail("the run wrote no rows in 60 s")
    child.send_signal(stop)
    _, stderr = child.communicate(timeout=60)
    assert child.returncode == 1
    assert len(stderr.strip().splitlines()) == 1 and "interrupted at t = " in stderr, stderr
    assert "Traceback" not in stderr
    status = records.read_status(folder)
    assert status["state"] == folders.STATE_FAILED and "partial summary" in status["error"]
    summary = records.read_json(folder / folders.SUMMARY_FILE)
    assert 0.0 < summary["simulated_seconds"] < 600.0
    assert records.load_rollout(folder).num_rows >= 100


def test_kill_stops_only_runs_and_sweeps_as_ctrl_c_does():
    """Other commands (view, report, figures, fidelity) keep SIGTERM's default: they die
    by the signal, as a supervisor expects, instead of saying they were interrupted."""
    from emorl.cli import _kill_stops_like_ctrl_c

    before = signal.getsignal(signal.SIGTERM)
    with _kill_stops_like_ctrl_c(False):
        assert signal.getsignal(signal.SIGTERM) is before
    with _kill_stops_like_ctrl_c(True):
        assert signal.getsignal(signal.SIGTERM) is not before
    assert signal.getsignal(signal.SIGTERM) is before


def test_help_lists_tables_as_one_json_option():
    result = subprocess.run(
        [sys.executable, "-m", "emorl.cli", "run", "--help"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert result.returncode == 0
    assert "--mind.emotions.dependencies JSON" in result.stdout
    assert "--mind.controller.actions JSON" in result.stdout
    assert "dependencies.0" not in result.stdout


def test_a_tiny_temperature_selects_greedily_and_the_robot_still_acts(tmp_path):
    """Boltzmann selection at a temperature near zero is the greedy choice, never NaN."""
    from emorl.mind.learner import boltzmann_probabilities

    p = boltzmann_probabilities(np.array([[1.0, 3.0, 2.0]]), np.array([1e-300]))
    np.testing.assert_array_equal(p, [[0.0, 1.0, 0.0]])
    import pyarrow.parquet as pq

    folder = quick_run(tmp_path, "cold", **{"mind.learner.temperature": 1e-300})
    summary = json.loads((folder / folders.SUMMARY_FILE).read_text())
    assert summary["decisions_per_hour"] > 0
    rollout = pq.read_table(folder / folders.ROLLOUT_FILE, columns=["x", "y"])
    path = np.hypot(np.diff(rollout.column("x")), np.diff(rollout.column("y"))).sum()
    assert path > ROBOT_MOVES_M, f"the robot travelled only {path:.3f} m in 10 s"


def test_a_physics_blow_up_is_one_line_naming_its_likely_cause(tmp_path):
    """An Euler-integrated wheel servo far too stiff for its inertia diverges at once; the
    run fails with one line that names the actuator and the fix, and no absl warning."""
    from emorl.world.khepera import ASSETS

    for name in ("arena.xml", "khepera.xml"):
        text = (ASSETS / name).read_text()
        text = text.replace('integrator="implicitfast"', 'integrator="Euler"')
        text = text.replace('kv="2.5e-4"', 'kv="1e3"').replace("-0.0032 0.0032", "-1e9 1e9")
        (tmp_path / name).write_text(text)
    result = subprocess.run(
        [sys.executable, "-m", "emorl.cli", "run", "--quick", "--quick-duration", "1",
         "--no-progress", "--no-figures", "--out", str(tmp_path / "run"),
         "--task.model", str(tmp_path / "arena.xml")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "blew up" in lines[0] and "actuator 'left'" in lines[0]
    assert "Euler" in lines[0] and "lower kv" in lines[0]


def test_an_old_config_with_a_renamed_field_names_what_replaces_it(tmp_path):
    """A config.json written before `task.spawn_clearance` became `task.spawn_margin` is
    refused in one line that names the new field, not as an unknown field."""
    path = tmp_path / "config.json"
    records.write_json(path, to_dict(RunConfig()))
    tree = records.read_json(path)
    tree["task"]["spawn_clearance"] = tree["task"].pop("spawn_margin") + 0.0275
    with pytest.raises(ValueError, match=r"spawn_clearance' is gone: use task\.spawn_margin"):
        from_dict(tree)
