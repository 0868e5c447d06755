"""The report's numbers: intervals and tests as scipy computes them, on known data."""

import json
from pathlib import Path

import numpy as np
import pytest
from scipy import stats as sps

from emorl.experiments import folders, records
from emorl.experiments.report import CLAIMS, ReportConfig, collect, gather, judge, report


def tiny_sweep(out: Path, seeds: int, *settings: str) -> Path:
    """A real sweep of learned against random selection, serial, without its report."""
    from emorl.experiments.sweep import SweepConfig, sweep

    grid = ("mind.controller.selection=learned,random",)
    return sweep(SweepConfig(out=str(out), grid=grid, set=settings, seeds=seeds,
                             backend="serial", progress=False, report=False))  # fmt: skip


def known_sweep(tmp_path, values: dict[str, list[float]]):
    """A sweep folder whose trials' summaries hold the given deaths per hour."""
    root = tmp_path / "sweep"
    trials = []
    for condition, deaths in values.items():
        for seed, d in enumerate(deaths):
            folder = root / "trials" / condition / f"seed-{seed}"
            folder.mkdir(parents=True)
            summary = {
                "deaths_per_hour": d, "mean_energy": 0.5 + d / 100, "collisions_per_hour": 1.0,
                "decisions_per_hour": 100.0 + d, "eaten_per_hour": 1.0,
                "emotion_changes_per_hour": 50.0 - d, "learning_curve": [],
                "time_per_emotion": {"happiness": 0.5, "sadness": 0.2, "fear": 0.1,
                                     "anger": 0.1, "neutral": 0.1},
            }  # fmt: skip
            records.write_json(folder / "summary.json", summary)
            records.write_status(folder, folders.STATE_FINISHED, 0)
            trials.append({"condition": condition, "seed": seed,
                           "folder": str(folder.relative_to(root))})  # fmt: skip
    records.write_json(root / "sweep.json", {"trials": trials})
    return root


def test_claim_rows_match_scipy(tmp_path):
    rng = np.random.default_rng(0)
    emotion = list(rng.normal(1.0, 0.5, 10))
    random = list(rng.normal(4.0, 1.0, 10))
    root = known_sweep(tmp_path, {"emotion": emotion, "random": random})
    data, failed = collect(gather(root).trials, ReportConfig())
    assert not failed
    row = judge(CLAIMS[0], data, ReportConfig())
    low, high = sps.t.interval(0.95, 9, loc=np.mean(emotion), scale=sps.sem(emotion))
    assert row["a"] == f"{np.mean(emotion):.3g} [{low:.3g}, {high:.3g}]"
    p = sps.ttest_ind(emotion, random, equal_var=False, alternative="less").pvalue
    assert row["p"] == f"{p:.3g}"
    assert row["verdict"] == "reproduced"


def test_a_claim_that_does_not_hold_is_reported_as_not_reproduced(tmp_path):
    rng = np.random.default_rng(1)
    root = known_sweep(tmp_path, {"emotion": list(rng.normal(6, 0.5, 10)),
                                  "random": list(rng.normal(3, 0.5, 10))})  # fmt: skip
    path = report(root)
    text = path.read_text()
    line = next(t for t in text.splitlines() if t.startswith("| 1."))
    assert "not reproduced" in line
    html = (root / "report.html").read_text()
    assert "not reproduced" in html and "<table>" in html
    for name in ("learning_curves.png", "conditions.png", "emotions.png"):
        assert (root / "figures" / name).stat().st_size > 1000


def test_missing_conditions_are_inconclusive_not_guessed(tmp_path):
    root = known_sweep(tmp_path, {"emotion": [1.0, 2.0, 1.5], "every-step": [3.0]})
    data, _ = collect(gather(root).trials, ReportConfig())
    row = judge(CLAIMS[1], data, ReportConfig())
    assert row["verdict"] == "inconclusive" and "fewer than 2" in row["why"]
    json.dumps(row)


def test_report_shows_the_comparisons_whose_two_conditions_the_sweep_has(tmp_path):
    rng = np.random.default_rng(2)
    root = known_sweep(tmp_path, {"emotion": list(rng.normal(6, 0.5, 5)),
                                  "timed-discount": list(rng.normal(2, 0.5, 5)),
                                  "random": list(rng.normal(4, 0.5, 5))})  # fmt: skip
    lines = report(root).read_text().splitlines()
    claims = [t for t in lines if t.startswith("| 1") or t.startswith("| 2")]
    assert any("emotion vs random" in t and "not reproduced" in t for t in claims)
    assert any("timed-discount vs random" in t and "| reproduced" in t for t in claims)
    assert not any("every-step" in t for t in lines)  # not in this sweep: no row


def test_corrupt_trials_are_reported_as_broken_and_the_report_goes_on(tmp_path):
    import pytest

    from emorl.cli import main

    root = tiny_sweep(tmp_path / "sweep", 2, "duration=4", "figures=false", "record=false")
    trials = sorted(root.glob("trials/*/seed-*"))
    corrupt = ["{}", '{"deaths_per_hour": "x"}', "not json"]
    for folder, text in zip(trials, corrupt, strict=False):
        (folder / folders.SUMMARY_FILE).write_text(text)
    text = report(root).read_text()
    assert text.count("broken trial") == len(corrupt)
    (root / folders.SWEEP_FILE).write_text(json.dumps({"spec": {}}))
    with pytest.raises(SystemExit) as stop:
        main(["report", str(root)])
    assert "no list of trials" in str(stop.value.code)


def test_every_reported_metric_is_windowed_as_the_header_says(tmp_path):
    """Each metric the report compares has a value per learning-curve window, so 'the last
    50 %' means the last half for all of them (decisions and emotion changes were once
    whole-run values); the windows tile the run, so their mean is the whole-run rate."""
    from emorl.experiments.config import RunConfig, replace
    from emorl.experiments.report import settled
    from emorl.experiments.results import METRICS
    from emorl.experiments.run import run

    changes = {"quick": True, "quick_duration": 20.0, "curve_window": 5.0, "progress": False,
               "figures": False, "record": False, "out": str(tmp_path / "run")}  # fmt: skip
    summary = json.loads((run(replace(RunConfig(), changes)) / "summary.json").read_text())
    curve = summary["learning_curve"]
    assert len(curve) == 4
    for metric in METRICS:
        assert all(metric in point for point in curve), metric
        whole = np.mean([point[metric] for point in curve])
        assert whole == pytest.approx(summary[metric], rel=1e-9, abs=1e-12), metric
        late = np.mean([point[metric] for point in curve[2:]])
        assert settled(summary, metric, 0.5) == pytest.approx(late)
    assert 0.0 <= summary["hungry_fraction"] <= 1.0


def test_holm_correction_turns_a_lone_marginal_claim_inconclusive():
    from emorl.experiments.report import correct_family

    rows = [
        {"p_value": 0.03, "verdict": "reproduced", "why": "p = 0.03"},
        {"p_value": 0.001, "verdict": "reproduced", "why": "p = 0.001"},
        {"p_value": 0.4, "verdict": "inconclusive", "why": "p = 0.4"},
        {"claim": "no data", "verdict": "inconclusive", "why": "fewer than 2 trials"},
    ]
    correct_family(rows, alpha=0.05)
    assert [r["holm"] for r in rows[:3]] == ["0.06", "0.003", "0.4"]
    assert [r["verdict"] for r in rows] == ["inconclusive", "reproduced", "inconclusive",
                                            "inconclusive"]  # fmt: skip
    assert "Holm" in rows[0]["why"] and "holm" not in rows[3]


def test_the_permutation_column_tests_the_same_hypothesis():
    from emorl.experiments import stats

    rng = np.random.default_rng(1)
    a, b = rng.normal(0.0, 1.0, 12), rng.normal(1.5, 1.0, 12)
    welch = stats.compare(a, b, alternative="less").p_value
    permuted = stats.permutation_p(a, b, "less")
    assert permuted < 0.01 and welch < 0.01
    assert abs(np.log10(permuted) - np.log10(welch)) < 1.0, (permuted, welch)
    same = rng.normal(0.0, 1.0, 12)
    assert stats.permutation_p(same, same + 0.01, "equivalent", margin=1.0) < 0.05
    assert stats.permutation_p(a, b, "not greater", margin=0.1) < 0.05


def test_deaths_are_counted_with_their_exposure_over_the_judged_half(tmp_path):
    import pyarrow.parquet as pq

    from emorl.experiments.config import RunConfig, replace
    from emorl.experiments.report import deaths_and_hours
    from emorl.experiments.run import run

    changes = {"quick": True, "quick_duration": 20.0, "curve_window": 5.0, "progress": False,
               "figures": False, "out": str(tmp_path / "run"), "task.drain_idle": 0.5,
               "task.drain_speed": 0.5}  # fmt: skip
    folder = run(replace(RunConfig(), changes))
    summary = json.loads((folder / "summary.json").read_text())
    deaths = pq.read_table(folder / "rollout.parquet", columns=["time", "deaths"]).to_pydict()
    late = [d for t, d in zip(deaths["time"], deaths["deaths"], strict=True) if t < 10.0]
    expected = summary["deaths"] - late[-1]
    count, hours = deaths_and_hours(summary, 0.5)
    assert expected >= 2, "the starving robot should die in the judged half"
    assert (count, hours) == (expected, pytest.approx(10.0 / 3600.0))


def test_the_claims_preset_has_every_protocol_claims_conditions(tmp_path):
    """Both learners' six claims and their supporting rows find their conditions in the
    claims preset, and a tiny real sweep of it reports them, Holm within each learner."""
    from emorl.experiments.presets import PRESETS
    from emorl.experiments.report import PROTOCOL_CLAIMS, PROTOCOL_SUPPORT
    from emorl.experiments.sweep import SweepConfig, sweep

    conditions = set(PRESETS["claims"])
    for claim in (*PROTOCOL_CLAIMS, *PROTOCOL_SUPPORT):
        assert {claim.a, claim.b} <= conditions, claim
    assert {c.family for c in PROTOCOL_CLAIMS} == {"paper", "timed"}
    root = sweep(SweepConfig(out=str(tmp_path / "claims"), preset="claims", seeds=2,
                             set=("duration=4", "figures=false"),
                             backend="serial", progress=False))  # fmt: skip
    text = (root / "report.md").read_text()
    assert text.count("[paper]") >= 6 and text.count("[timed]") >= 6
    assert "p (Holm)" in text and "deaths rate ratio" in text
    assert "## Claim 6 on one trace" in text  # the learners' trials were recorded
    for learner in ("paper", "timed"):
        for label in ("happiness <-> negative switches", "dominant-emotion changes"):
            assert f"| {learner} | 2 | {label} |" in text, (learner, label)


def test_hormones_replayed_on_one_trace_change_only_the_feelings(tmp_path):
    """The same recorded sensations felt twice: with hormones a bump's fear outlasts the
    bump; without, the feelings equal the sensations, so the dominant emotion follows them
    alone, step by step as the emotion model itself gives it."""
    import dataclasses

    from emorl.experiments.config import RunConfig, replace
    from emorl.experiments.inertia import changes_per_hour, replay_moods, trace_inertia
    from emorl.experiments.run import run
    from emorl.mind.emotions import EMOTIONS, EmotionConfig, EmotionModel
    from emorl.mind.sensations import SENSATIONS

    fear, dt = EMOTIONS.index("fear"), 0.02
    calm, pain = [0.0] * 8, [0.0, 1.0] + [0.0] * 6  # a hard bump: pain alone
    trace = np.array([calm] * 50 + [pain] * 5 + [calm] * 100)
    moods = replay_moods(trace, EmotionConfig(), dt=dt)
    assert (moods[54] == fear).all(), "the bump frightened neither"
    after = moods[55:80]  # the half second after the bump
    assert (after[:, 0] == fear).all(), "the hormones held no fear past the bump"
    assert not (after[:, 1] == fear).any(), "without hormones, fear outlived the bump"
    bare = EmotionModel([dataclasses.replace(EmotionConfig(), hormone_gain=0.0)], dt)
    np.testing.assert_array_equal(moods[:, 1], [bare.step(row[None]).dominant[0] for row in trace])

    folder = run(replace(RunConfig(), {"quick": True, "quick_duration": 30.0, "progress": False,
                                       "figures": False, "out": str(tmp_path / "r")}))  # fmt: skip
    table = records.load_rollout(folder)
    recorded = np.stack([table.column(f"sensation_{s}").to_numpy() for s in SENSATIONS], 1)
    half = recorded[len(recorded) // 2 :]
    replayed = replay_moods(half, EmotionConfig(), dt=dt)
    with_, without = changes_per_hour(replayed[:, 0], dt), changes_per_hour(replayed[:, 1], dt)
    numbers = trace_inertia(folder, fraction=0.5)
    assert (numbers["changes_with"], numbers["direct_with"]) == with_
    assert (numbers["changes_without"], numbers["direct_without"]) == without
    total, direct = changes_per_hour(np.array([0, 0, 2, 2, 0, -1, 1]), dt=1.0)
    assert (total, direct) == (4 * 3600 / 7, 2 * 3600 / 7)


def test_a_direct_switch_is_happiness_to_a_negative_emotion_or_back():
    from emorl.experiments.summary import mood_sign

    # NEUTRAL, happiness, sadness, fear, anger
    np.testing.assert_array_equal(mood_sign(np.array([-1, 0, 1, 2, 3])), [0, 1, -1, -1, -1])


def test_holm_takes_a_nan_p_as_never_significant():
    from emorl.experiments.report import correct_family

    rows = [{"p_value": float("nan"), "verdict": "inconclusive", "why": "constant"},
            {"p_value": 0.01, "verdict": "reproduced", "why": "p = 0.01"}]  # fmt: skip
    correct_family(rows, alpha=0.05)
    assert [r["holm"] for r in rows] == ["1", "0.02"] and rows[1]["verdict"] == "reproduced"


def test_the_sensitivity_study_runs_and_draws_each_metric_against_each_knob(tmp_path):
    from emorl.experiments.sweep import SweepConfig, sweep

    root = sweep(SweepConfig(out=str(tmp_path / "study"), preset="sensitivity", seeds=2,
                             set=("duration=4", "figures=false"), backend="serial",
                             progress=False))  # fmt: skip
    figure = root / "figures" / "sensitivity.png"
    assert figure.is_file() and figure.stat().st_size > 10_000
    assert "sensitivity.png" in (root / "report.md").read_text()


def test_the_data_file_rebuilds_the_sweeps_report_byte_for_byte(tmp_path):
    from emorl.cli import main

    root = tiny_sweep(tmp_path / "tiny", 3, "duration=8", "figures=false", "curve_window=2")
    data = tmp_path / "data" / "tiny.json"
    main(["report", str(root), "--out", str(tmp_path / "from-sweep"), "--data", str(data)])
    main(["report", str(data), "--out", str(tmp_path / "from-data")])
    for name in ("report.md", "report.html"):
        assert (tmp_path / "from-data" / name).read_bytes() == (
            tmp_path / "from-sweep" / name
        ).read_bytes()
    stored = json.loads(data.read_text())
    assert set(stored["trials"]) == {"selection=learned", "selection=random"}
    assert len(stored["trials"]["selection=random"]) == 3 and stored["failed"] == []
    assert data.stat().st_size < 60_000  # compact: summaries, not rollouts


COMMITTED = Path(__file__).resolve().parents[1] / "docs" / "results"
"""The committed reports, each beside the data file it is rebuilt from."""
CLAIMS_PARTS = sorted((COMMITTED / "data" / "claims").glob("part-*.json"))
"""The final claims sweep's data, one file per stretch it ran in."""
REBUILT = {
    "sensitivity": ([COMMITTED / "data" / "sensitivity.json"], COMMITTED / "sensitivity"),
    "claims": (CLAIMS_PARTS, COMMITTED),
}
"""A committed report -> its data files and the folder it is committed in."""


@pytest.mark.parametrize("name", sorted(REBUILT))
def test_the_committed_reports_rebuild_from_their_data_byte_for_byte(tmp_path, name):
    sources, committed = REBUILT[name]
    report(sources, tmp_path)
    for file in ("report.md", "report.html"):
        assert (tmp_path / file).read_bytes() == (committed / file).read_bytes(), file


def test_a_report_is_the_same_from_parts_in_any_order_and_from_their_merged_file(tmp_path):
    """Real parts of seeds 0-4 and 10-14: a data file's JSON keys are sorted as text
    (seed "10" before "2"), and the permutation tests' resamples depend on the order."""
    from emorl.experiments.report import gather_parts, write_data

    parts = [COMMITTED / "data" / "claims" / f"part-{p}.json" for p in ("3", "1")]
    cfg = ReportConfig()
    merged = write_data(gather_parts(parts, cfg), tmp_path / "merged.json", "test", cfg)
    for name, sources in (("a", parts), ("b", parts[::-1]), ("c", [merged])):
        report(sources, tmp_path / name)
    for file in ("report.md", "report.html"):
        first = (tmp_path / "a" / file).read_bytes()
        assert first == (tmp_path / "b" / file).read_bytes() == (tmp_path / "c" / file).read_bytes()
    seeds = [t["seed"] for t in gather_parts([merged], cfg).trials if t["condition"] == "paper"]
    assert seeds == [0, 1, 2, 3, 4, 10, 11, 12, 13, 14], seeds


def test_a_file_that_is_not_report_data_gets_one_line(tmp_path):
    mine = tmp_path / "notes.json"
    mine.write_text(json.dumps({"trials": [1, 2]}))
    with pytest.raises(SystemExit) as stop:
        from emorl.cli import main

        main(["report", str(mine)])
    text = str(stop.value.code)
    assert "not a report data file" in text and "\n" not in text
    assert json.loads(mine.read_text()) == {"trials": [1, 2]}


def test_data_never_replaces_a_file_that_is_not_report_data(tmp_path):
    from emorl.cli import main

    root = known_sweep(tmp_path, {"emotion": [1.0, 2.0], "random": [8.0, 9.0]})
    mine = tmp_path / "notes.txt"
    mine.write_text("mine")
    for target in (root / "sweep.json", mine):
        before = target.read_bytes()
        with pytest.raises(SystemExit) as stop:
            main(["report", str(root), "--data", str(target)])
        assert str(stop.value.code).endswith(
            "exists and is not a report data file; name a new file"
        )
        assert target.read_bytes() == before
    data = tmp_path / "data.json"
    main(["report", str(root), "--data", str(data), "--out", str(tmp_path / "a")])
    main(["report", str(root), "--data", str(data), "--out", str(tmp_path / "b")])  # replaced
    with pytest.raises(SystemExit) as stop:
        main(["report", str(root), "--out", str(mine)])
    assert str(stop.value.code).endswith("exists and is not a folder; pick another --out")


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d["trials"]["random"].update(zero=d["trials"]["random"].pop("0")),
         "has the seed 'zero', not a whole number"),
        (lambda d: d.update(failed="x"), "its 'failed' is not a list of trials"),
        (lambda d: d.update(failed=[{"condition": "random"}]), "its 'failed' is not a list"),
    ],
)  # fmt: skip
def test_a_hand_edited_data_file_gets_one_line(tmp_path, edit, message):
    from emorl.cli import main

    root = known_sweep(tmp_path, {"emotion": [1.0, 2.0], "random": [8.0, 9.0]})
    data = tmp_path / "data.json"
    main(["report", str(root), "--data", str(data), "--out", str(tmp_path / "a")])
    stored = json.loads(data.read_text())
    edit(stored)
    data.write_text(json.dumps(stored))
    with pytest.raises(SystemExit) as stop:
        main(["report", str(data), "--out", str(tmp_path / "b")])
    text = str(stop.value.code)
    assert message in text and "\n" not in text, text
    assert not (tmp_path / "b").exists()


def test_merged_parts_keep_claim_6_counts_in_seed_order_and_refuse_unnamed_ones(tmp_path):
    from emorl.experiments.report import Evidence, gather_parts, write_data

    def counts(seed: int) -> dict[str, float]:
        return {"seed": seed, "changes_with": 1.0 + seed, "changes_without": 9.0,
                "direct_with": 0.0, "direct_without": 2.0}  # fmt: skip

    cfg = ReportConfig()
    late = Evidence("claims", [], {"paper": [counts(3), counts(2)]}, ("b",))
    early = Evidence("claims", [], {"paper": [counts(0)], "timed": [counts(1)]}, ("a",))
    paths = [
        write_data(e, tmp_path / f"{i}.json", "test", cfg) for i, e in enumerate((late, early))
    ]
    merged = gather_parts(paths, cfg)
    assert [c["seed"] for c in merged.traces["paper"]] == [0, 2, 3]
    assert merged.name == "claims" and merged.kernels == ("a", "b")
    older = {k: v for k, v in counts(5).items() if k != "seed"}  # written before parts
    unnamed = write_data(Evidence("old", [], {"paper": [older]}), tmp_path / "o.json", "", cfg)
    with pytest.raises(records.RunFolderError, match="do not name their seeds"):
        gather_parts([paths[0], unnamed], cfg)
