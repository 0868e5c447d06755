"""`emorl sweep` and `emorl report`: backends agree, resume works, bad specs stop early."""

import json
from pathlib import Path

import pytest

from emorl.cli import main
from emorl.experiments import records
from emorl.experiments.report import report
from emorl.experiments.sweep import (
    SweepConfig,
    folder_name,
    load_results,
    plan,
    results,
    sweep,
)
from emorl.world.khepera import ARENA_XML

TINY = ("duration=6", "figures=false", "record=false")


def tiny(tmp_path, name, **changes):
    base = dict(
        out=str(tmp_path / name),
        grid=("mind.controller.selection=learned,random",),
        set=TINY,
        seeds=2,
        workers=2,
        progress=False,
        report=False,
    )
    return SweepConfig(**{**base, **changes})


def summaries(root):
    data = json.loads((root / "sweep.json").read_text())
    out = {}
    for trial in data["trials"]:
        summary = records.read_json(root / trial["folder"] / "summary.json")
        out[(trial["condition"], trial["seed"])] = summary
    return out


def test_serial_process_and_ray_backends_give_identical_summaries(tmp_path):
    serial = summaries(sweep(tiny(tmp_path, "serial", backend="serial")))
    process = summaries(sweep(tiny(tmp_path, "process", backend="process")))
    assert len(serial) == 4 and serial == process
    pytest.importorskip("ray", reason="the ray extra is installed in CI (pip install .[ray])")
    ray = summaries(sweep(tiny(tmp_path, "ray", backend="ray", ray_local=True)))
    assert ray == serial


def test_an_interrupted_sweep_rerun_finishes_only_the_missing_trials(tmp_path):
    full = sweep(tiny(tmp_path, "full", backend="serial"))
    report(full)
    spec = tiny(tmp_path, "resumed", backend="serial")
    trials = plan(spec)
    # Interrupt: run the first trial only, and leave the second half-written.
    from emorl.experiments.sweep import run_trial

    run_trial(trials[0])
    run_trial(trials[1])
    (tmp_path / "resumed" / trials[1].folder.split("resumed/")[1] / "status.json").write_text(
        json.dumps({"state": "running", "rows": 0, "error": None})
    )
    first = tmp_path / trials[0].folder.split(str(tmp_path) + "/")[1] / "summary.json"
    stamp = first.stat().st_mtime_ns
    resumed = sweep(spec)
    assert first.stat().st_mtime_ns == stamp, "a finished trial was run again"
    assert summaries(resumed) == summaries(full)
    report(resumed)
    strip = lambda text: text.replace("resumed", "X").replace("full", "X")  # noqa: E731
    assert strip((resumed / "report.md").read_text()) == strip((full / "report.md").read_text())


def test_a_failing_trial_is_recorded_and_the_sweep_goes_on(tmp_path):
    bad_model = tmp_path / "broken.xml"
    bad_model.write_text("<mujoco><worldbody><geom type='sphere' size='1'/></worldbody></mujoco>")
    good_model = ARENA_XML
    spec = tiny(
        tmp_path,
        "failing",
        backend="serial",
        seeds=1,
        grid=(f"task.model={bad_model},{good_model}", "mind.controller.selection=learned,random"),
    )
    root = sweep(spec)
    results = load_results(root)
    assert len(results) == 4
    failed = [r for r in results if "error" in r]
    assert len(failed) == 2 and all("missing" in r["error"] for r in failed)
    assert sum("summary" in r for r in results) == 2
    report(root)
    assert "Failed or missing trials" in (root / "report.md").read_text()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--grid", "mind.controller.bogus=1,2"], "unknown config field 'mind.controller.bogus'"),
        ([], "empty grid"),
        (["--grid", "mind.controller.reward=emotion,cake"], "choose one of emotion, sensation"),
        (["--grid", "seed"], "write it as FIELD=VALUE"),
        (["--grid", "duration=1", "--seeds", "0"], "--seeds 0: give 1 to 1000000 seeds"),
        (["--preset", "nope"], "unknown preset 'nope'"),
        (["--grid", "duration=abc"], "is not a number"),
        (["--grid", "seed=5,6"], "seed cannot be set in a sweep"),
        (["--grid", "duration=5,6", "--set", "seed=7"], "seed cannot be set in a sweep"),
        (["--grid", "duration=5,6", "--set", "out=elsewhere"], "out cannot be set in a sweep"),
        (["--grid", "duration=5,6", "duration=7,8"], "duration is given twice"),
        (["--grid", "duration=5,6", "--set", "record=false", "record=true"], "given twice"),
        (["--grid", "duration=5,6", "--set", "duration=7"], "both a condition's field and"),
        (["--grid", "duration=5,6", "--backend", "ray"], "pass --ray-local to accept"),
        (["--grid", "duration=5", "--seeds", "2", "--record-seeds", "2"], "seed 2 is not one of"),
        (["--grid", "duration=5", "--first-seed", "3", "--record-seeds", "0"], "seeds 3 .. 12"),
        (["--grid", "duration=5", "--first-seed", "-1"], "--first-seed -1: must be an integer"),
        (
            ["--preset", "paper", "--grid", "duration=1"],
            "--preset paper and --grid are alternatives",
        ),
        (["--grid", "duration=1,,2"], "has an empty value"),
        (["--grid", "duration=5", "--ray-local"], "--ray-local is for --backend ray"),
        (["--grid", "duration=5", "--ray-address", "auto"], "--ray-address is for --backend ray"),
    ],
)
def test_bad_sweep_specs_get_one_line_errors_before_any_trial(tmp_path, args, message):
    out = tmp_path / "sweep"
    with pytest.raises(SystemExit) as stop:
        main(["sweep", "--out", str(out), *args])
    text = str(stop.value.code)
    assert len(text.splitlines()) == 1 and message in text, text
    assert not (out / "trials").exists()


def test_results_of_a_sweep_without_a_folder_leave_nothing_behind(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    spec = SweepConfig(
        out="",
        grid=("mind.controller.selection=random",),
        set=("duration=1", "record=false", "figures=false"),
        seeds=1,
        backend="serial",
        report=False,
        progress=False,
    )
    (trial,) = results(spec)
    assert trial["condition"] == "selection=random" and "summary" in trial, trial
    assert not any(tmp_path.iterdir())


def test_trials_of_conditions_that_differ_per_robot_share_batches(tmp_path):
    from emorl.experiments.sweep import batches

    spec = tiny(
        tmp_path,
        "packing",
        seeds=5,
        grid=("mind.controller.reward=emotion,sensation", "mind.learner.hidden_units=10,12"),
    )
    trials = plan(spec)
    packed = batches(trials, size=4, workers=1)
    assert sorted(len(b) for b in packed) == [3, 3, 3, 3, 4, 4]  # 2 groups of 10, split evenly
    for batch in packed:  # hidden units set array shapes: never mixed; rewards are mixed
        assert len({t.changes["mind.learner.hidden_units"] for t in batch}) == 1
    assert any(len({t.changes["mind.controller.reward"] for t in b}) == 2 for b in packed)
    assert sorted(t.folder for b in packed for t in b) == sorted(t.folder for t in trials)
    assert len(batches(trials[:4], size=32, workers=2)) == 2  # every worker gets work


def test_the_batch_size_is_not_part_of_a_trial(tmp_path):
    first = sweep(tiny(tmp_path, "resized", backend="serial", batch_size=4))
    stamps = {p: p.stat().st_mtime_ns for p in first.rglob("summary.json")}
    again = sweep(tiny(tmp_path, "resized", backend="serial", batch_size=1))
    assert {p: p.stat().st_mtime_ns for p in again.rglob("summary.json")} == stamps
    alone = summaries(sweep(tiny(tmp_path, "alone", backend="serial", batch_size=1)))
    assert summaries(first) == alone


def test_conditions_whose_names_escape_alike_get_their_own_folders(tmp_path):
    """Two model paths that escape to the same characters ('/' and '_' both become '_')."""
    grid = (f"task.model={tmp_path}/ts1/arena.xml,{tmp_path}/ts1_arena.xml",)
    trials = plan(tiny(tmp_path, "escape", grid=grid, seeds=1))
    assert len(trials) == 2
    assert len({t.folder for t in trials}) == 2, [t.folder for t in trials]


def test_a_sweep_whose_every_trial_fails_says_so_and_exits_non_zero(tmp_path):
    out = tmp_path / "all-failed"
    args = ["sweep", "--out", str(out), "--grid", "mind.controller.selection=random,arbiter",
            "--set", *TINY, "task.spawn_margin=10", "--seeds", "1", "--backend", "serial",
            "--no-progress", "--no-report"]  # fmt: skip
    with pytest.raises(SystemExit) as stop:
        main(args)
    text = str(stop.value.code)
    assert len(text.splitlines()) == 1 and "every trial of the sweep failed (2)" in text, text
    assert all("error" in r for r in load_results(out))


@pytest.mark.parametrize(
    "extra, message",
    [(["--bogus"], "unknown option --bogus"), (["--out"], "option --out needs a value")],
)
def test_report_refuses_unknown_options_in_one_line(tmp_path, extra, message):
    with pytest.raises(SystemExit) as stop:
        main(["report", str(tmp_path), *extra])
    text = str(stop.value.code)
    assert len(text.splitlines()) == 1 and message in text, text


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--duration", "3"], "unknown option --duration; a trial's setting goes in --set:"
         " --set duration=3"),
        (["--mind.learner.replay-rate=0.5"], "--set mind.learner.replay_rate=0.5"),
        (["--seed", "3"], "unknown option --seed; the sweep gives each condition --seeds"),
        (["--bogus"], "unknown option --bogus ("),
    ],
)  # fmt: skip
def test_a_run_option_given_to_a_sweep_says_how_a_sweep_sets_it(tmp_path, extra, message):
    """tyro would offer `--duration` (of `emorl run`), which a sweep does not take."""
    out = tmp_path / "never"
    with pytest.raises(SystemExit) as stop:
        main(["sweep", "--out", str(out), *extra])
    text = str(stop.value.code)
    assert len(text.splitlines()) == 1 and message in text, text
    assert not out.exists()


def test_a_sweep_named_by_another_path_or_moved_resumes_its_finished_trials(tmp_path, monkeypatch):
    """Resume matches trials by what they compute, not by how their folder was spelled:
    a moved sweep, named by a relative path, reruns nothing and keeps every result."""
    first = sweep(tiny(tmp_path, "here", backend="serial"))
    before = summaries(first)
    moved = tmp_path / "moved"
    first.rename(moved)
    monkeypatch.chdir(tmp_path)
    stamps = {p: p.stat().st_mtime_ns for p in moved.glob("trials/*/*/summary.json")}
    again = sweep(tiny(tmp_path, "moved", backend="serial", out="moved"))
    assert len(stamps) == 4
    assert {p: p.stat().st_mtime_ns for p in moved.glob("trials/*/*/summary.json")} == stamps
    assert summaries(again) == before


def test_a_sweep_folder_of_other_conditions_or_a_run_folder_is_refused(tmp_path):
    root = sweep(tiny(tmp_path, "one", backend="serial", seeds=1))
    other = ("mind.controller.selection=arbiter,random",)
    with pytest.raises(ValueError, match="holds a sweep of other conditions or settings"):
        sweep(tiny(tmp_path, "one", backend="serial", seeds=1, grid=other))
    sweep(tiny(tmp_path, "one", backend="serial", seeds=1, grid=other, overwrite=True))
    run_folder = root / "trials"
    with pytest.raises(ValueError, match="holds no sweep.json"):
        sweep(tiny(tmp_path, "x", backend="serial", seeds=1, out=str(run_folder)))
    trial = next(root.glob("trials/*/seed-0"))
    with pytest.raises(ValueError, match="is a run folder, not a sweep folder"):
        sweep(tiny(tmp_path, "x", backend="serial", seeds=1, out=str(trial)))


def test_a_crafted_sweep_json_cannot_reach_outside_the_sweep(tmp_path):
    root = sweep(tiny(tmp_path, "crafted", backend="serial", seeds=1))
    data = json.loads((root / "sweep.json").read_text())
    data["trials"][0]["folder"] = "../../elsewhere"
    (root / "sweep.json").write_text(json.dumps(data))
    with pytest.raises(records.RunFolderError, match="outside the sweep folder"):
        load_results(root)
    with pytest.raises(SystemExit) as stop:
        main(["report", str(root)])
    assert "outside the sweep folder" in str(stop.value.code)


@pytest.mark.parametrize("stop", ["ctrl-c", "kill", "kill-int"])
def test_ctrl_c_stops_a_process_sweep_in_one_line_and_keeps_what_finished(tmp_path, stop):
    """Ctrl-C reaches the sweep and its worker processes (one process group, as from a
    terminal); `kill` (SIGTERM to the sweep alone) and `kill -INT` (SIGINT to the sweep
    alone, which once left the workers running) stop it the same way: finished
    trials keep their bytes, running ones say interrupted, the command prints one line,
    and no worker outlives it."""
    import os
    import signal
    import subprocess
    import sys
    import time

    root = tmp_path / "sweep"
    command = [sys.executable, "-m", "emorl.cli", "sweep", "--out", str(root), "--grid",
               "duration=2,600", "--set", "record=false", "figures=false", "--seeds", "3",
               "--workers", "2", "--batch-size", "1", "--no-progress", "--no-report"]  # fmt: skip
    # 6 batches on 2 workers: when it is stopped, a long one is queued behind the running
    child = subprocess.Popen(
        command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        start_new_session=True,
        # `kill`: started as a script's background job is, with SIGINT ignored
        preexec_fn=lambda: signal.signal(
            signal.SIGINT, signal.SIG_IGN if stop == "kill" else signal.SIG_DFL
        ),
    )  # fmt: skip
    short = [root / "trials" / "duration=2" / f"seed-{s}" / "summary.json" for s in (0, 1, 2)]
    long = [root / "trials" / "duration=600" / f"seed-{s}" for s in (0,)]
    deadline = time.time() + 120
    while time.time() < deadline and not (
        all(p.exists() for p in short) and all((f / "status.json").exists() for f in long)
    ):
        time.sleep(0.2)
    time.sleep(2)  # let the long trials run a little, then press Ctrl-C
    kept = {p: p.read_bytes() for p in short}
    workers = Path(f"/proc/{child.pid}/task/{child.pid}/children").read_text().split()
    assert workers
    if stop == "ctrl-c":
        os.killpg(child.pid, signal.SIGINT)
    elif stop == "kill-int":
        os.kill(child.pid, signal.SIGINT)
    else:
        os.kill(child.pid, signal.SIGTERM)
    _, stderr = child.communicate(timeout=60)  # the queued 600 s trials never start
    deadline = time.time() + 30
    while time.time() < deadline and any(Path(f"/proc/{w}").exists() for w in workers):
        time.sleep(0.2)
    assert not [w for w in workers if Path(f"/proc/{w}").exists()], "a worker outlived it"
    assert child.returncode == 1
    assert stderr.strip().splitlines() == [
        "emorl sweep: interrupted; what finished is kept, and a rerun resumes"
    ], stderr
    assert {p: p.read_bytes() for p in short} == kept
    for folder in long:
        status = records.read_status(folder)
        assert status["state"] == "failed" and "interrupted at t = " in status["error"]
    queued = root / "trials" / "duration=600" / "seed-2"
    assert not (queued / "status.json").exists()  # it never started


def test_once_a_sweep_is_told_to_stop_a_second_signal_kills_it_at_once():
    """The handlers a sweep installs over its workers are put back when it ends, but not
    once a signal has stopped it: while its workers wind up, a second one kills."""
    import os
    import signal
    import time
    from concurrent.futures import ProcessPoolExecutor

    from emorl.experiments.sweep import _stop_workers_on_signal

    before = {each: signal.getsignal(each) for each in (signal.SIGTERM, signal.SIGINT)}
    try:
        with ProcessPoolExecutor(1) as pool:
            _stop_workers_on_signal(pool)()  # no signal came: the handlers before are back
            assert {each: signal.getsignal(each) for each in before} == before
            restore = _stop_workers_on_signal(pool)
            with pytest.raises(KeyboardInterrupt):
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(5)  # the handler runs before this ends
            restore()
            assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
            ignored = before[signal.SIGINT] is signal.SIG_IGN  # a background job's stays so
            expected = signal.SIG_IGN if ignored else signal.SIG_DFL
            assert signal.getsignal(signal.SIGINT) is expected
    finally:
        for each, handler in before.items():
            signal.signal(each, handler)


def test_record_seeds_keep_only_their_rollouts_in_one_shared_batch(tmp_path):
    changes = dict(set=("duration=6", "figures=false"), backend="serial", workers=1)
    kept = sweep(tiny(tmp_path, "kept", record_seeds=(1,), **changes))
    every = sweep(tiny(tmp_path, "every", **changes))
    for condition in ("selection=learned", "selection=random"):
        trials = kept / "trials" / folder_name(condition)
        assert not (trials / "seed-0" / "rollout.parquet").exists()
        assert (trials / "seed-1" / "rollout.parquet").is_file()
        metadata = records.read_json(trials / "seed-0" / "metadata.json")
        assert metadata["batch_size"] == 4  # recorded and unrecorded trials shared a batch
    assert summaries(kept) == summaries(every)


def test_a_trial_finished_before_a_config_field_existed_is_not_rerun(tmp_path):
    spec = tiny(tmp_path, "older", backend="serial")
    root = sweep(spec)
    config = root / plan(spec)[0].folder.split("older/")[1] / "config.json"
    tree = json.loads(config.read_text())
    del tree["physics"]  # as a trial written before the field was added
    config.write_text(json.dumps(tree))
    from emorl.experiments.sweep import finished_result

    assert finished_result(plan(spec)[0]) is not None
    tree["duration"] = 7.0  # a changed value is still a changed trial
    config.write_text(json.dumps(tree))
    assert finished_result(plan(spec)[0]) is None


def test_a_sweep_run_in_parts_by_seed_range_reports_as_the_whole_sweep(tmp_path):
    """Seeds 0-2 in one sweep, or 0-1 and 2 in two (two machines): the merged parts' data
    give the whole sweep's report byte for byte, and no trial may be in two parts."""
    changes = dict(set=("duration=6", "figures=false", "curve_window=2"), backend="serial")
    whole = sweep(tiny(tmp_path / "whole", "tiny", seeds=3, **changes))
    first = sweep(tiny(tmp_path / "first", "tiny", seeds=2, **changes))
    last = sweep(tiny(tmp_path / "last", "tiny", seeds=1, first_seed=2, **changes))
    assert [t.seed for t in plan(tiny(tmp_path, "x", seeds=2, first_seed=5))] == [5, 6] * 2
    assert summaries(last) == {k: v for k, v in summaries(whole).items() if k[1] == 2}
    parts = []
    for root in (first, last):
        parts.append(root.parent / "tiny.json")
        main(["report", str(root), "--data", str(parts[-1]), "--out", str(root.parent / "r")])
    merged = tmp_path / "merged.json"
    main(["report", *map(str, parts), "--data", str(merged), "--out", str(tmp_path / "m")])
    main(["report", str(whole), "--out", str(tmp_path / "w")])
    main(["report", str(merged), "--out", str(tmp_path / "d")])
    for name in ("report.md", "report.html"):
        expected = (tmp_path / "w" / name).read_bytes()
        assert (tmp_path / "m" / name).read_bytes() == expected
        assert (tmp_path / "d" / name).read_bytes() == expected
    assert "Every trial ran on numeric kernels" in (tmp_path / "w" / "report.md").read_text()
    before = merged.read_bytes()
    with pytest.raises(SystemExit) as stop:
        main(["report", str(parts[0]), str(merged), "--out", str(tmp_path / "twice")])
    text = str(stop.value.code)
    assert "seed 0 is also in" in text and "--first-seed" in text and "\n" not in text
    assert merged.read_bytes() == before


def test_a_sweep_stopped_on_one_machine_is_continued_on_another_from_its_data(tmp_path):
    """`--done` skips what a data file holds finished: the second part runs only the
    unfinished trial, and the two parts' data report as the whole sweep, byte for byte."""
    changes = dict(set=("duration=6", "figures=false", "curve_window=2"), backend="serial")
    whole = sweep(tiny(tmp_path / "whole", "tiny", seeds=2, **changes))
    stopped = sweep(tiny(tmp_path / "first", "tiny", seeds=2, **changes))
    (stopped / "trials" / folder_name("selection=random") / "seed-1" / "status.json").unlink()
    first = tmp_path / "first.json"
    main(["report", str(stopped), "--data", str(first), "--out", str(tmp_path / "r1")])
    assert len(json.loads(first.read_text())["failed"]) == 1  # not run yet, as if stopped
    rest = sweep(tiny(tmp_path / "rest", "tiny", seeds=2, done=(str(first),), **changes))
    listed = json.loads((rest / "sweep.json").read_text())["trials"]
    assert [(t["condition"], t["seed"]) for t in listed] == [("selection=random", 1)]
    second = tmp_path / "second.json"
    main(["report", str(rest), "--data", str(second), "--out", str(tmp_path / "r2")])
    main(["report", str(first), str(second), "--out", str(tmp_path / "m")])
    main(["report", str(whole), "--out", str(tmp_path / "w")])
    for name in ("report.md", "report.html"):
        assert (tmp_path / "m" / name).read_bytes() == (tmp_path / "w" / name).read_bytes()
    with pytest.raises(SystemExit) as stop:
        main(["sweep", "--out", str(tmp_path / "x"), "--grid", "duration=5", "--done", "nope.json"])
    assert "--done nope.json: no such file" in str(stop.value.code)


def test_an_out_that_is_a_file_or_done_data_of_other_settings_is_refused(tmp_path):
    from emorl.cli import main

    mine = tmp_path / "notes.txt"
    mine.write_text("mine")
    with pytest.raises(SystemExit) as stop:
        main(["sweep", "--out", str(mine), "--grid", "duration=1", "--seeds", "1"])
    assert str(stop.value.code).endswith("exists and is not a folder; pick another --out")
    assert mine.read_text() == "mine"

    root = sweep(tiny(tmp_path, "done", backend="serial", seeds=1))
    data = tmp_path / "done.json"
    main(["report", str(root), "--data", str(data), "--out", str(tmp_path / "report")])
    other = tmp_path / "other"
    with pytest.raises(SystemExit) as stop:
        main(["sweep", "--out", str(other), "--grid", "mind.controller.selection=learned,random",
              "--set", "duration=1", "--seeds", "1", "--done", str(data)])  # fmt: skip
    text = str(stop.value.code)
    assert "ran 6 s, this sweep's trials run 1 s" in text and "\n" not in text, text
    assert not other.exists()


def test_figures_of_a_sweep_name_the_broken_trials_they_skip(tmp_path, capsys):
    from emorl.cli import main

    root = sweep(tiny(tmp_path, "figures", backend="serial", seeds=1))
    broken = sorted(root.glob("trials/*/seed-0"))[0]
    (broken / "summary.json").write_text('{"bumps": "x"}')
    main(["figures", str(root)])
    printed = capsys.readouterr().out
    assert "figures of 1 run(s) drawn" in printed
    assert f"skipped {broken}: broken trial" in printed
    assert not (broken / "figures").exists()
