"""`emorl report`: does the sweep reproduce the paper's claims? Tables, tests, figures.

Each claim of SPEC section 6 is one row: the conditions compared, their means
with 95 % intervals over seeds, the test, its p-value and a verdict
(reproduced / not reproduced / inconclusive) by the rules of `stats.verdict`.
Metrics are taken over the second half of each run, once learning has had
time to settle. The margins for "no difference" and "at least as good" claims
are fixed here, before any data is seen, and printed with the results.
"""

from __future__ import annotations

import contextlib
import dataclasses
import html
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from scipy import stats as sps

from emorl.experiments import records, stats
from emorl.experiments.figures import save
from emorl.experiments.folders import FIGURES_DIR as FIGURES
from emorl.experiments.folders import METADATA_FILE, REPORT_HTML, REPORT_MD, ROLLOUT_FILE
from emorl.experiments.presets import (
    INTERVALS,
    KNOBS,
    LEARNERS,
    REFERENCES,
    SENSITIVITY,
    knob_condition,
)
from emorl.experiments.results import METRICS, load_results, summary_problem, trial_folder
from emorl.experiments.summary import HOUR
from emorl.mind.emotions import MOODS

CI = f"{round(stats.CONFIDENCE * 100)} %"
"""The confidence level of every interval in the report, as its labels print it."""


@dataclasses.dataclass(frozen=True)
class ReportConfig:
    """How the claims are judged (fixed before looking at the data)."""

    deaths_margin: float = 1.15
    """Deaths per hour within which two conditions count as equivalent (TOST) or one as
    no worse (non-inferiority): a quarter of the arbiter - random gap in the pilot
    (4.58 an hour; docs/experiments.md, "Protocol")."""
    eaten_margin: float = 2.31
    """The same for energy eaten per hour: a quarter of that gap (9.26 an hour)."""
    hungry_margin: float = 0.044
    """The same for the fraction of time hungry: a quarter of that gap (0.177)."""
    alpha: float = stats.ALPHA
    """Significance level of every test."""
    settled_fraction: float = 0.5
    """Metrics are averaged over this last fraction of each run's learning curve."""


MARGINS = {"eaten_per_hour": "eaten_margin", "hungry_fraction": "hungry_margin",
           "deaths_per_hour": "deaths_margin"}  # fmt: skip
"""Each primary metric's ReportConfig margin: the smallest difference that counts on it,
so also the difference the power column is computed for."""


@dataclasses.dataclass(frozen=True)
class Claim:
    number: int
    text: str
    a: str
    b: str
    metric: str
    rule: stats.Claim
    margin: str = ""
    """Name of the ReportConfig margin this claim needs, if any."""
    family: str = ""
    """The learner whose family of claims this one belongs to (Holm's correction runs
    within a family)."""


CLAIMS = (
    Claim(1, "Behaviour-based learning with emotion reward beats random selection",
          "emotion", "random", "deaths_per_hour", "less"),
    Claim(2, "With every-step re-evaluation, emotion reward does not learn (near random)",
          "every-step", "random", "deaths_per_hour", "equivalent", "deaths_margin"),
    Claim(3, "A sensation reward also works with emotion-triggered transitions",
          "sensation-reward", "random", "deaths_per_hour", "less"),
    Claim(4, "Hormone-distorted and raw perception do not differ",
          "emotion", "raw-perception", "deaths_per_hour", "equivalent", "deaths_margin"),
    Claim(5, "Emotion-triggered transitions are at least as good as fixed intervals",
          "emotion", "interval-trigger", "deaths_per_hour", "not greater", "deaths_margin"),
    Claim(6, "Emotional states have inertia: hormones make the dominant emotion change less",
          "emotion", "no-hormones", "emotion_changes_per_hour", "less"),
)  # fmt: skip
"""The six claims of SPEC section 6, each as one test between two conditions."""

SUPPORTING = (
    Claim(1, "... and with more energy", "emotion", "random", "mean_energy", "greater"),
    Claim(2, "Action-level control with emotion reward vs behaviour-level learning",
          "actions", "emotion", "deaths_per_hour", "greater"),
    Claim(5, "... with fewer decisions", "emotion", "interval-trigger",
          "decisions_per_hour", "less"),
    Claim(0, "The hand-written arbiter beats random selection (task calibration)",
          "arbiter", "random", "deaths_per_hour", "less"),
    Claim(1, "A learner discounting per second, values starting high, beats random selection",
          "timed-discount", "random", "deaths_per_hour", "less"),
)  # fmt: skip
"""Comparisons beside the claims. A claim or comparison is shown when the sweep has both of
its conditions (failed trials count: they show as inconclusive)."""


def protocol_claims(learner: str) -> tuple[Claim, ...]:
    """The six claims under one learner of the claims preset, on the protocol's primary
    metric (energy eaten per hour; deaths as a rate beside it), in one Holm family."""
    L, eaten = learner, "eaten_per_hour"  # noqa: N806
    return (
        Claim(1, f"[{L}] Behaviour-based learning with emotion reward beats random selection",
              L, "random", eaten, "greater", family=L),
        Claim(2, f"[{L}] Action-level learning with emotion reward is no better than random",
              f"{L}-actions", "random", eaten, "equivalent", "eaten_margin", family=L),
        Claim(3, f"[{L}] A sensation reward also works with emotion-triggered transitions",
              f"{L}-sensation-reward", "random", eaten, "greater", family=L),
        Claim(4, f"[{L}] Hormone-distorted and raw perception do not differ",
              L, f"{L}-raw-perception", eaten, "equivalent", "eaten_margin", family=L),
        Claim(5, f"[{L}] Emotion-triggered transitions are at least as good as an interval"
              " trigger making as many decisions",
              L, f"{L}-interval-matched", eaten, "not less", "eaten_margin", family=L),
        Claim(6, f"[{L}] Hormones stop direct jumps between happiness and negative emotions",
              L, f"{L}-no-hormones", "direct_switches_per_hour", "less", family=L),
    )  # fmt: skip


def protocol_support(learner: str) -> tuple[Claim, ...]:
    """Supporting rows of the claims preset under one learner."""
    L = learner  # noqa: N806
    rows = [
        Claim(1, f"[{L}] ... and is hungry less of the time", L, "random", "hungry_fraction",
              "less"),
        Claim(1, f"[{L}] ... and dies less", L, "random", "deaths_per_hour", "less"),
        Claim(2, f"[{L}] Every-step re-evaluation with emotion reward vs random",
              f"{L}-every-step", "random", "eaten_per_hour", "equivalent", "eaten_margin"),
        Claim(6, f"[{L}] Hormones make the dominant emotion change less",
              L, f"{L}-no-hormones", "emotion_changes_per_hour", "less"),
    ]  # fmt: skip
    rows += [
        Claim(5, f"[{L}] ... at least as good as a {s:g} s interval", L,
              f"{L}-interval-{s:g}s", "eaten_per_hour", "not less", "eaten_margin")
        for s in INTERVALS
    ]  # fmt: skip
    return tuple(rows)


PROTOCOL_CLAIMS = tuple(c for learner in LEARNERS for c in protocol_claims(learner))
"""The claims as the protocol judges them: every claim under both learners."""
PROTOCOL_SUPPORT = tuple(c for learner in LEARNERS for c in protocol_support(learner))


def settled(summary: dict[str, Any], metric: str, fraction: float) -> float:
    """A metric over the last `fraction` of the run (whole-run value if no curve)."""
    curve = summary.get("learning_curve") or []
    keep = curve[int(len(curve) * (1.0 - fraction)) :] if curve else []
    if keep and metric in keep[0]:
        return float(np.mean([w[metric] for w in keep]))
    return float(summary[metric])


def deaths_and_hours(summary: dict[str, Any], fraction: float) -> tuple[int, float]:
    """Deaths counted over the last `fraction` of a run, and the hours they were counted in
    (the exposure of a rate test): from the learning curve's windows."""
    curve = summary.get("learning_curve") or []
    keep = curve[int(len(curve) * (1.0 - fraction)) :]
    if len(keep) < 1:  # a run shorter than one window: the whole run
        hours = float(summary.get("simulated_seconds", 0.0)) / HOUR
        return int(summary.get("deaths", 0)), hours
    starts = [0.0] + [w["time"] for w in curve[:-1]]
    spans = [w["time"] - t for w, t in zip(curve, starts, strict=True)][-len(keep) :]
    deaths = sum(w["deaths_per_hour"] * span / HOUR for w, span in zip(keep, spans, strict=True))
    return int(round(deaths)), sum(spans) / HOUR


def collect(
    results: list[dict[str, Any]], cfg: ReportConfig
) -> tuple[dict[str, dict[str, np.ndarray]], list]:
    """Per condition, per metric, the values over seeds; and the failed trials."""
    values: dict[str, dict[str, list[float]]] = {}
    failed = []
    for item in results:
        if "summary" not in item:
            failed.append(item)
            continue
        per = values.setdefault(item["condition"], {m: [] for m in METRICS})
        for metric in METRICS:
            if metric in item["summary"]:  # an older summary may lack a newer metric
                per[metric].append(settled(item["summary"], metric, cfg.settled_fraction))
        per.setdefault("_summaries", []).append(item["summary"])
        per.setdefault("_deaths", []).append(
            deaths_and_hours(item["summary"], cfg.settled_fraction)
        )
    arrays = {
        c: {m: (v if m.startswith("_") else np.asarray(v)) for m, v in per.items()}
        for c, per in values.items()
    }
    return arrays, failed


def _fmt_ci(values: np.ndarray) -> str:
    if len(values) == 0:
        return "n/a"
    if len(values) < 2:
        return f"{values.mean():.3g} (n={len(values)})" if len(values) else "n/a"
    ci = stats.mean_ci(values)
    return f"{ci.mean:.3g} [{ci.low:.3g}, {ci.high:.3g}]"


def judge(claim: Claim, data, cfg: ReportConfig) -> dict[str, str]:
    """One table row: means with intervals, the test, p and the verdict."""
    row = {"claim": f"{claim.number}. {claim.text}" if claim.number else claim.text,
           "compared": f"{claim.a} vs {claim.b}", "metric": METRICS[claim.metric]}  # fmt: skip
    a = data.get(claim.a, {}).get(claim.metric)
    b = data.get(claim.b, {}).get(claim.metric)
    if a is None or b is None or len(a) < 2 or len(b) < 2:
        missing = [c for c, v in ((claim.a, a), (claim.b, b)) if v is None or len(v) < 2]
        row.update(a="n/a", b="n/a", difference="-", test="-", p="-", holm="-",
                   permutation="-", power="-", rate="-", verdict="inconclusive",
                   why=f"fewer than 2 finished trials of {', '.join(missing)}")  # fmt: skip
        return row
    margin = getattr(cfg, claim.margin) if claim.margin else None
    v = stats.verdict(a, b, claim.rule, margin=margin, alpha=cfg.alpha)
    evidence = v.evidence[0]
    test = evidence.test + (f", margin {margin:g}" if margin is not None else "")
    diff = stats.difference_ci(a, b)
    rate = "-"
    if claim.metric == "deaths_per_hour":  # deaths also as a rate with exposure
        (ka, ha), (kb, hb) = (np.sum(data[c]["_deaths"], axis=0) for c in (claim.a, claim.b))
        side = claim.rule if claim.rule in ("less", "greater") else "two-sided"
        if min(ha, hb) > 0.0:
            rr = stats.rate_ratio(int(ka), float(ha), int(kb), float(hb), alternative=side)
            rate = f"{rr.ratio:.3g} [{rr.low:.3g}, {rr.high:.3g}], p {rr.p_value:.3g}"
    effect = claim.margin or MARGINS.get(claim.metric, "")
    power = stats.power(a, b, claim.rule, getattr(cfg, effect), cfg.alpha) if effect else math.nan
    row.update(
        a=_fmt_ci(a),
        b=_fmt_ci(b),
        difference=f"{diff.difference:.3g} [{diff.low:.3g}, {diff.high:.3g}]",
        test=f"{claim.rule}: {test}",
        p=f"{evidence.p_value:.3g}",
        p_value=evidence.p_value,
        permutation=f"{stats.permutation_p(a, b, claim.rule, margin):.3g}",
        power="-" if math.isnan(power) else f"{power:.2f}",
        rate=rate,
        holm="-",
        verdict=v.outcome,
        why=v.reason,
    )
    return row


def correct_family(rows: list[dict[str, Any]], alpha: float) -> None:
    """Holm's correction across a family of claims (those judged from data): each row gets
    its adjusted p, and a claim whose adjusted p is not below alpha is no longer reproduced
    but inconclusive, however small its own p."""
    judged = [r for r in rows if "p_value" in r]
    # A NaN p (constant, equal samples) is never significant: it enters as 1.
    raw = [r["p_value"] if np.isfinite(r["p_value"]) else 1.0 for r in judged]
    adjusted = stats.holm(raw) if judged else []
    for row, p in zip(judged, adjusted, strict=True):
        row["holm"] = f"{p:.3g}"
        if row["verdict"] == "reproduced" and not p < alpha:
            row["verdict"] = "inconclusive"
            row["why"] += (
                f"; but not after Holm's correction across the {len(judged)} claims"
                f" (adjusted p = {p:.3g})"
            )


TRACE_CONDITIONS = ("emotion", *LEARNERS)
"""The learner conditions whose recorded trials claim 6 is replayed on."""
TRACE_COLUMNS = ("condition", "n", "metric", "with", "without", "p", "verdict")
TRACE_HEADERS = ("learner", "trials", "per simulated hour", f"with hormones: mean [{CI} CI]",
                 "without", "p (Wilcoxon, paired, with < without)", "verdict")  # fmt: skip


def trace_claim(traces: dict[str, list[dict[str, float]]], cfg: ReportConfig) -> list[dict]:
    """Claim 6 on one trace (`inertia`): each recorded trial of a learner condition felt
    again with and without hormones; a paired one-sided Wilcoxon test per count."""
    rows = []
    for condition, values in traces.items():
        for what, label in (("direct", "happiness <-> negative switches"),
                            ("changes", "dominant-emotion changes")):  # fmt: skip
            with_, without = (
                np.array([v[f"{what}_{k}"] for v in values]) for k in ("with", "without")
            )
            if np.all(with_ == without):
                p = 1.0  # the hormones changed nothing on any trace
            else:
                p = float(sps.wilcoxon(with_, without, alternative="less").pvalue)
            if p < cfg.alpha:
                verdict = "reproduced"
            elif np.mean(with_) >= np.mean(without):
                verdict = "not reproduced"  # the hormones did not lower it at all
            else:
                verdict = "inconclusive"
            rows.append({"condition": condition, "n": str(len(values)), "metric": label,
                         "with": _fmt_ci(with_), "without": _fmt_ci(without),
                         "p": f"{p:.3g}", "verdict": verdict})  # fmt: skip
    return rows


COLUMNS = ("claim", "compared", "metric", "a", "b", "difference", "test", "p", "holm",
           "permutation", "power", "rate", "verdict")  # fmt: skip
HEADERS = ("claim", "conditions (a vs b)", "metric", f"a: mean [{CI} CI]", f"b: mean [{CI} CI]",
           f"a - b [{CI} CI]", "test", "p", "p (Holm)", "p (permutation)", "power at the margin",
           f"deaths rate ratio a/b [{CI} CI], Poisson p", "verdict")  # fmt: skip


def _md_table(rows: list[dict[str, str]], columns, headers) -> list[str]:
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for row in rows:
        lines.append("| " + " | ".join(str(row[c]).replace("|", "/") for c in columns) + " |")
    return lines


def _html_table(rows: list[dict[str, str]], columns, headers) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in headers)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(r[c]))}</td>" for c in columns) + "</tr>"
        for r in rows
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


CURVE_METRICS = ("eaten_per_hour", "hungry_fraction", "deaths_per_hour")
"""The protocol's primary metrics and deaths: the learning curves' rows."""
CURVES_PER_PANEL = 6
"""Conditions per panel of the learning curves: more lines than this do not read."""


def curve_groups(conditions: list[str]) -> dict[str, list[str]]:
    """The learning curves' panels: for the claims preset, the references, and per learner
    its variants and its triggers; otherwise the conditions in order, a few per panel."""
    groups: dict[str, list[str]] = {}
    if refs := [c for c in REFERENCES if c in conditions]:
        groups["references"] = refs
    for learner in LEARNERS:
        if learner not in conditions:
            continue
        own = [c for c in conditions if c.startswith(f"{learner}-")]
        variants = [c for c in own if "-interval-" not in c][: CURVES_PER_PANEL - 1]
        triggers = [c for c in own if "-interval-" in c][: CURVES_PER_PANEL - 1]
        groups[f"{learner}: reward, perception, control"] = [learner, *variants]
        if triggers:
            groups[f"{learner}: decision triggers"] = [learner, *triggers]
    placed = {c for group in groups.values() for c in group}
    rest = [c for c in conditions if c not in placed]
    for k in range(0, len(rest), CURVES_PER_PANEL):
        groups[f"conditions {k + 1}-{min(k + CURVES_PER_PANEL, len(rest))}"] = rest[
            k : k + CURVES_PER_PANEL
        ]
    return groups


def learning_curves(data, out: Path) -> Path:
    """Small multiples: each primary metric (rows) over simulated hours for each group of
    conditions (columns), mean and 95 % band over seeds."""
    groups = curve_groups(list(data))
    fig, axes = plt.subplots(len(CURVE_METRICS), len(groups), squeeze=False,
                             figsize=(3.6 * len(groups), 2.6 * len(CURVE_METRICS)),
                             sharex=True)  # fmt: skip
    for col, (title, conditions) in enumerate(groups.items()):
        for row, metric in enumerate(CURVE_METRICS):
            ax = axes[row][col]
            for c in conditions:
                curves = [s["learning_curve"] for s in data[c]["_summaries"]
                          if s["learning_curve"] and metric in s["learning_curve"][0]]  # fmt: skip
                if not curves:
                    continue
                n = min(len(k) for k in curves)
                hours = np.array([w["time"] for w in curves[0][:n]]) / HOUR
                y = np.array([[w[metric] for w in k[:n]] for k in curves])
                (line,) = ax.plot(hours, y.mean(axis=0), lw=1.2, label=c)
                if len(y) > 1:
                    cis = [stats.mean_ci(v) for v in y.T]
                    ax.fill_between(hours, [ci.low for ci in cis], [ci.high for ci in cis],
                                    alpha=0.15, color=line.get_color())  # fmt: skip
            if row == 0:
                ax.set_title(title, fontsize=9)
                if ax.get_legend_handles_labels()[0]:
                    ax.legend(fontsize=6)
            if col == 0:
                ax.set_ylabel(METRICS[metric], fontsize=8)
            if row == len(CURVE_METRICS) - 1:
                ax.set_xlabel("simulated time (h)")
    fig.suptitle(f"Learning curves (mean and {CI} CI over seeds, per curve window)")
    return save(fig, out / "learning_curves.png")


VERDICT_COLOURS = {"reproduced": "tab:green", "not reproduced": "tab:red",
                   "inconclusive": "0.45"}  # fmt: skip


MARGIN_RULES = {"equivalent": (-1.0, 1.0), "not less": (-1.0,), "not greater": (1.0,)}
"""The claims judged against a margin, and the side(s) of zero their margin lies on."""


def forest(judged: list[tuple[Claim, dict[str, Any]]], data, cfg: ReportConfig, out: Path):
    """Each claim's effect, a - b with its 95 % interval, one panel per metric, the margin
    dashed where the claim has one, coloured by verdict (after Holm). Margin claims also
    show the 90 % interval (at alpha 0.05), which a TOST or non-inferiority test passes
    exactly when it lies within the margin."""
    panels: dict[str, list[tuple[Claim, dict[str, Any]]]] = {}
    for claim, row in judged:
        a, b = data.get(claim.a, {}).get(claim.metric), data.get(claim.b, {}).get(claim.metric)
        if a is not None and b is not None and len(a) > 1 and len(b) > 1:
            panels.setdefault(claim.metric, []).append((claim, row))
    if not panels:
        return None
    tallest = max(len(v) for v in panels.values())
    fig, axes = plt.subplots(1, len(panels), squeeze=False,
                             figsize=(5.2 * len(panels), 1.0 + 0.42 * tallest))  # fmt: skip
    for ax, (metric, rows) in zip(axes[0], panels.items(), strict=True):
        for k, (claim, row) in enumerate(rows):
            ci = stats.difference_ci(data[claim.a][metric], data[claim.b][metric])
            colour = VERDICT_COLOURS.get(row["verdict"], "0.45")
            spread = [[ci.difference - ci.low], [ci.high - ci.difference]]
            ax.errorbar(ci.difference, k, xerr=spread, fmt="o", color=colour, capsize=3)
            if claim.rule in MARGIN_RULES:  # the interval these tests' verdicts answer to
                inner = stats.difference_ci(data[claim.a][metric], data[claim.b][metric],
                                            confidence=1.0 - 2.0 * cfg.alpha)  # fmt: skip
                ax.plot([inner.low, inner.high], [k, k], color=colour, lw=4, alpha=0.45)
            if claim.margin:
                margin = getattr(cfg, claim.margin)
                for side in MARGIN_RULES.get(claim.rule, (-1.0, 1.0)):
                    ax.plot([side * margin] * 2, [k - 0.35, k + 0.35], ls="--", color="0.3",
                            lw=0.8)  # fmt: skip
        ax.axvline(0.0, color="0.6", lw=0.8)
        ax.set_yticks(range(len(rows)),
                      [f"{c.number} {c.family or ''}: {c.a} - {c.b}" for c, _ in rows],
                      fontsize=7)  # fmt: skip
        ax.invert_yaxis()
        ax.set_xlabel(f"a - b, {METRICS[metric]}")
    handles = [plt.Line2D([], [], marker="o", ls="", color=c, label=v)
               for v, c in VERDICT_COLOURS.items()]  # fmt: skip
    handles.append(
        plt.Line2D(
            [],
            [],
            color="0.45",
            lw=4,
            alpha=0.45,
            label=f"{round((1 - 2 * cfg.alpha) * 100)} % interval (TOST, non-inferiority)",
        )
    )
    handles.append(plt.Line2D([], [], ls="--", color="0.3", label="margin"))
    axes[0][-1].legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1))
    fig.suptitle(f"Each claim's effect: difference of means with its {CI} interval")
    return save(fig, out / "forest.png")


def figures(judged, data, cfg: ReportConfig, out: Path) -> list[str]:
    """The report's figures (learning curves, the claims' forest plot, per-condition bars,
    emotions, the sensitivity study's); returns their file names."""
    out.mkdir(parents=True, exist_ok=True)
    names = [learning_curves(data, out).name]
    if (plot := forest(judged, data, cfg, out)) is not None:
        names.append(plot.name)
    conditions = list(data)

    metrics = ("deaths_per_hour", "mean_energy", "collisions_per_hour", "decisions_per_hour")
    fig, axes = plt.subplots(1, len(metrics), figsize=(16, 4))
    for ax, metric in zip(axes, metrics, strict=True):
        means, lows, highs = [], [], []
        for c in conditions:
            v = data[c][metric]
            ci = stats.mean_ci(v) if len(v) > 1 else None
            means.append(v.mean())
            lows.append(v.mean() - ci.low if ci else 0.0)
            highs.append(ci.high - v.mean() if ci else 0.0)
        ax.bar(range(len(conditions)), means, yerr=[lows, highs], capsize=2, color="tab:blue")
        ax.set_xticks(range(len(conditions)), conditions, rotation=60, ha="right", fontsize=7)
        ax.set_title(METRICS[metric], fontsize=9)
    names.append(save(fig, out / "conditions.png").name)

    fig, ax = plt.subplots(figsize=(10, 4))
    bottom = np.zeros(len(conditions))
    for mood in MOODS:
        share = np.array(
            [np.mean([s["time_per_emotion"][mood] for s in data[c]["_summaries"]])
             for c in conditions]
        )  # fmt: skip
        ax.bar(range(len(conditions)), share, bottom=bottom, label=mood)
        bottom += share
    ax.set_xticks(range(len(conditions)), conditions, rotation=60, ha="right", fontsize=7)
    ax.set_title("time per dominant emotion")
    ax.legend(fontsize=7, loc="upper right")
    names.append(save(fig, out / "emotions.png").name)
    if any(c in data for c in SENSITIVITY if c not in LEARNERS and c != "random"):
        names.append(sensitivity_figure(data, out).name)
    return names


SENSITIVITY_METRICS = ("eaten_per_hour", "deaths_per_hour", "hungry_fraction")
"""What the reward-and-survival study plots against each knob."""


def sensitivity_figure(data: dict[str, Any], out: Path) -> Path:
    """Small multiples: each metric (columns) against each knob (rows), one line per
    learner with 95 % intervals over seeds, random selection as a band."""
    fig, axes = plt.subplots(len(KNOBS), len(SENSITIVITY_METRICS), figsize=(12, 9),
                             squeeze=False)  # fmt: skip
    for row, (name, (label, values, _)) in enumerate(KNOBS.items()):
        for col, metric in enumerate(SENSITIVITY_METRICS):
            ax = axes[row][col]
            if "random" in data and len(data["random"].get(metric, [])) > 1:
                ci = stats.mean_ci(data["random"][metric])
                ax.axhspan(ci.low, ci.high, color="0.85", label=f"random ({CI} CI)")
            for learner in LEARNERS:
                points = [(v, data[c][metric]) for v in values
                          if (c := knob_condition(learner, name, v)) in data
                          and len(data[c].get(metric, [])) > 1]  # fmt: skip
                if not points:
                    continue
                cis = [stats.mean_ci(y) for _, y in points]
                xs = [v for v, _ in points]
                ax.errorbar(xs, [c.mean for c in cis],
                            yerr=[[c.mean - c.low for c in cis], [c.high - c.mean for c in cis]],
                            marker="o", capsize=3, label=learner)  # fmt: skip
            ax.set_xlabel(label)
            ax.set_ylabel(METRICS[metric])
            if row == 0 and col == 0:
                ax.legend(fontsize=7)
    fig.suptitle(f"Claim 1 against the reward and survival knobs (mean, {CI} CI over seeds)")
    return save(fig, out / "sensitivity.png")


def judge_claims(data, failed: list, cfg: ReportConfig) -> list[tuple[Claim, dict[str, Any]]]:
    """Every claim whose two conditions the sweep has, judged, Holm-corrected within each
    learner's family: (claim, its table row)."""
    present = set(data) | {f["condition"] for f in failed}
    claims = [c for c in (*CLAIMS, *PROTOCOL_CLAIMS) if {c.a, c.b} <= present]
    rows = [judge(c, data, cfg) for c in claims]
    for family in dict.fromkeys(c.family for c in claims):  # Holm within each learner's
        correct_family([r for r, c in zip(rows, claims, strict=True) if c.family == family],
                       cfg.alpha)  # fmt: skip
    return list(zip(claims, rows, strict=True))


def sweep_claims(source: Path, cfg: ReportConfig = ReportConfig()):
    """A sweep's judged claims and per-condition data from its summaries alone (no
    rollouts replayed): what the viewer's sweep page shows."""
    data, failed = collect(gather(source, cfg, replay=False).trials, cfg)
    return judge_claims(data, failed, cfg), data


DATA_FORMAT = 1
"""Version of the report's data file (`write_data`)."""
DATA_FIX = "give a sweep folder, or a file written by emorl report --data"
"""How a report input that is not a data file is put right."""


@dataclasses.dataclass(frozen=True)
class Evidence:
    """What a report is computed from: every trial's summary or error, and claim 6's counts
    on each recorded learner trial. From a sweep folder (the counts replayed from its
    rollouts) or from the compact data file `write_data` makes of it, which rebuilds the
    same report byte for byte without the rollouts."""

    name: str
    """The sweep's name, as the report's header gives it."""
    trials: list[dict[str, Any]]
    """Per trial, by condition name and then seed (`in_order`): condition, seed, and its
    summary or its error."""
    traces: dict[str, list[dict[str, float]]]
    """Per learner condition, claim 6's four counts on each of its recorded trials (and,
    in data files written since parts could be merged, its seed)."""
    kernels: tuple[str, ...] = ()
    """The numeric-kernel fingerprints (`emorl.experiments.kernels`) of the machines that
    ran the finished trials; empty where not known (data files written before)."""


def in_order(trials: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Trials by condition name, then seed, so that a report is the same byte for byte
    from a sweep folder, from its data file (whose JSON keys are sorted as text: seed
    "10" before "2") and from parts merged in any order. The order matters beyond the
    tables: the permutation tests' resamples depend on it."""
    return sorted(trials, key=lambda t: (t["condition"], int(t["seed"])))


def _traces_in_order(traces: dict[str, list[dict[str, float]]]) -> dict[str, list]:
    """Claim 6's counts by condition name, each condition's in seed order where they name
    their seeds (data files written before parts could be merged do not)."""
    return {
        c: sorted(v, key=lambda t: int(t["seed"])) if all("seed" in t for t in v) else v
        for c, v in sorted(traces.items())
    }


def gather(source: Path, cfg: ReportConfig = ReportConfig(), replay: bool = True) -> Evidence:
    """The evidence of a sweep folder, or of a data file written by `write_data`. `replay`
    False leaves out claim 6's counts on a sweep folder (replaying its rollouts is slow)."""
    source = Path(source)
    if source.is_file():
        return read_data(source, cfg)
    from emorl.experiments.inertia import traces_inertia

    trials = in_order(load_results(source))
    if not replay:
        return Evidence(source.name, trials, {})
    finished = [(r, trial_folder(source, r)) for r in trials if "summary" in r]
    kernels = set()
    for _, folder in finished:  # a trial written before metadata named its kernels: none
        with contextlib.suppress(records.RunFolderError, KeyError, TypeError):
            kernels.add(records.read_json(folder / METADATA_FILE)["numeric_kernels"])
    traces = {}
    for condition in TRACE_CONDITIONS:
        recorded = [(r["seed"], f) for r, f in finished
                    if r["condition"] == condition and (f / ROLLOUT_FILE).is_file()]  # fmt: skip
        if len(recorded) >= 2:
            counts = traces_inertia([f for _, f in recorded], cfg.settled_fraction)
            seeds = [seed for seed, _ in recorded]
            traces[condition] = [{"seed": seed, **c} for seed, c in zip(seeds, counts, strict=True)]
    return Evidence(source.name, trials, _traces_in_order(traces), tuple(sorted(kernels)))


UNRECORDED_KERNELS = "unrecorded"
"""How the report names the kernels of a merged part whose data file does not say."""


def gather_parts(sources: list[Path], cfg: ReportConfig = ReportConfig()) -> Evidence:
    """The evidence of one sweep, or of a sweep run in parts (by seed range, `emorl sweep
    --first-seed`, or continued elsewhere, `--done`): each part's data file merged into
    one, every condition's trials and claim 6's counts in seed order. A trial unfinished
    in one part and finished in another counts as finished; one finished in two parts is
    refused."""
    if len(sources) == 1:
        return gather(sources[0], cfg)
    parts = [gather(Path(source), cfg) for source in sources]
    finished = {(t["condition"], int(t["seed"])) for p in parts for t in p.trials
                if "summary" in t}  # fmt: skip
    seen: dict[tuple[str, int], Path] = {}
    by_condition: dict[str, dict[tuple[str, int], dict[str, Any]]] = {}
    traces: dict[str, list[dict[str, float]]] = {}
    for source, part in zip(sources, parts, strict=True):
        for item in part.trials:
            key = (item["condition"], int(item["seed"]))
            if "summary" not in item:  # unfinished: unless a part finished it, the last says why
                if key not in finished:
                    by_condition.setdefault(key[0], {})[key] = item
                continue
            if key in seen:
                raise records.RunFolderError(
                    f"{source}: {key[0]} seed {key[1]} is also in {seen[key]}; merge parts"
                    " that ran different seeds (emorl sweep --first-seed, --done)"
                )
            seen[key] = Path(source)
            by_condition.setdefault(key[0], {})[key] = item
        for condition, counts in part.traces.items():
            if counts and not all("seed" in c for c in counts):
                raise records.RunFolderError(
                    f"{source}: its claim 6 counts do not name their seeds, so they cannot"
                    " be merged; write its data file again with emorl report --data"
                )
            traces.setdefault(condition, []).extend(counts)
    trials = in_order([item for items in by_condition.values() for item in items.values()])
    traces = _traces_in_order(traces)
    names = sorted({part.name for part in parts})
    kernels = sorted({k for part in parts for k in part.kernels})
    if any(not p.kernels and any("summary" in t for t in p.trials) for p in parts):
        kernels.append(UNRECORDED_KERNELS)  # a part written before data files named them
    return Evidence(" + ".join(names), trials, traces, tuple(kernels))


def write_data(evidence: Evidence, path: Path, command: str, cfg: ReportConfig) -> Path:
    """The evidence as one compact JSON file: summaries by condition and seed, the failed
    trials, claim 6's counts (computed over the last `settled_fraction`)."""
    trials: dict[str, dict[str, Any]] = {}
    for item in evidence.trials:
        if "summary" in item:
            trials.setdefault(item["condition"], {})[str(item["seed"])] = item["summary"]
    failed = [{k: item[k] for k in ("condition", "seed", "error")}
              for item in evidence.trials if "summary" not in item]  # fmt: skip
    data = {"format": DATA_FORMAT, "name": evidence.name, "command": command,
            "settled_fraction": cfg.settled_fraction, "trials": trials, "failed": failed,
            "traces": evidence.traces, "numeric_kernels": list(evidence.kernels)}  # fmt: skip
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    records.write_json(path, data)
    return path


def _data_seed(path: Path, condition: str, seed: str) -> int:
    """A data file's seed key as an int, or one line naming the file and the key."""
    try:
        return int(seed)
    except ValueError:
        raise records.RunFolderError(
            f"{path}: condition {condition!r} has the seed {seed!r}, not a whole number;"
            " restore the file or write it again with emorl report --data"
        ) from None


def _is_failure(item: Any) -> bool:
    return (isinstance(item, dict) and isinstance(item.get("condition"), str)
            and isinstance(item.get("seed"), int) and not isinstance(item.get("seed"), bool)
            and isinstance(item.get("error"), str))  # fmt: skip


def is_data_file(path: Path) -> bool:
    """Whether `path` is a file that `write_data` wrote (so that --data may replace it)."""
    try:
        data = records.read_json(path)
    except records.RunFolderError:
        return False
    return isinstance(data, dict) and data.get("format") == DATA_FORMAT and "trials" in data


def read_data(path: Path, cfg: ReportConfig) -> Evidence:
    """The evidence a data file holds, checked (one line naming the file if it is not one)."""
    data = records.read_json(path, fix=DATA_FIX)
    trials = data.get("trials") if isinstance(data, dict) else None
    if not isinstance(trials, dict) or not all(isinstance(v, dict) for v in trials.values()):
        raise records.RunFolderError(
            f"{path}: not a report data file (no trials by condition and seed); {DATA_FIX}"
        )
    fraction = data.get("settled_fraction", cfg.settled_fraction)
    if data.get("traces") and fraction != cfg.settled_fraction:
        raise records.RunFolderError(
            f"{path}: its claim 6 counts are over the last {fraction:.0%} of each run, the"
            f" report's over {cfg.settled_fraction:.0%}; report from the sweep folder instead"
        )
    items = []
    for condition, seeds in trials.items():
        for seed, summary in seeds.items():
            problem = summary_problem(summary)
            item = {"condition": condition, "seed": _data_seed(path, condition, seed)}
            items.append({**item, "summary": summary} if problem is None
                         else {**item, "error": f"broken trial: {problem}"})  # fmt: skip
    failed = data.get("failed", [])
    if not isinstance(failed, list) or not all(_is_failure(f) for f in failed):
        raise records.RunFolderError(
            f"{path}: its 'failed' is not a list of trials (condition, seed, error); restore"
            " the file or write it again with emorl report --data"
        )
    items += [dict(f) for f in failed]
    kernels = tuple(data.get("numeric_kernels", ()))
    name = str(data.get("name", path.stem))
    return Evidence(name, in_order(items), _traces_in_order(dict(data.get("traces", {}))), kernels)


def _kernels_note(kernels: tuple[str, ...]) -> str:
    """The header's sentence on the machines the trials ran on, where the data says."""
    if not kernels:
        return ""
    if len(kernels) == 1:
        return f" Every trial ran on numeric kernels {kernels[0]}."
    return (f" The trials ran on machines of {len(kernels)} numeric kernels "
            f"({', '.join(kernels)}): a seed's trial would differ in its bits, not its "
            "statistics, on another (docs/engine.md).")  # fmt: skip


def report(
    source: Path | Sequence[Path], out: Path | None = None, cfg: ReportConfig = ReportConfig()
) -> Path:
    """Write report.md, report.html and figures for a sweep folder, a data file, or the data
    files of a sweep's parts (`gather_parts`); returns report.md. Without `out`, beside the
    data: in the sweep folder, or the (first) data file's folder."""
    sources = [Path(source)] if isinstance(source, str | Path) else [Path(s) for s in source]
    first = sources[0]
    out = Path(out) if out else (first.parent if first.is_file() else first)
    if out.exists() and not out.is_dir():
        raise records.RunFolderError(f"{out} exists and is not a folder; pick another --out")
    evidence = gather_parts(sources, cfg)
    data, failed = collect(evidence.trials, cfg)
    judged = judge_claims(data, failed, cfg)
    rows = [row for _, row in judged]
    present = set(data) | {f["condition"] for f in failed}
    support = [judge(c, data, cfg) for c in (*SUPPORTING, *PROTOCOL_SUPPORT)
               if {c.a, c.b} <= present]  # fmt: skip
    names = figures(judged, data, cfg, out / FIGURES) if data else []
    traces = trace_claim(evidence.traces, cfg)

    condition_rows = []
    for c, per in data.items():
        row = {"condition": c, "n": str(len(per["deaths_per_hour"]))}
        row.update({m: _fmt_ci(per[m]) for m in METRICS})
        condition_rows.append(row)
    ccols = ("condition", "n", *METRICS)
    cheads = ("condition", "seeds", *METRICS.values())

    md = ["# emorl: does the sweep reproduce the paper's claims?", ""]
    md += [f"Sweep: `{evidence.name}`. Metrics over the last "
           f"{cfg.settled_fraction:.0%} of each run, mean and {CI} t-interval over seeds. "
           f"Tests: Welch t-tests (one-sided in the claimed direction), TOST for "
           f"'no difference' and non-inferiority for 'at least as good', at margins of "
           f"{cfg.eaten_margin:g} energy eaten/h, {cfg.hungry_margin:g} of the time hungry "
           f"and {cfg.deaths_margin:g} deaths/h; alpha = {cfg.alpha:g}, with Holm's "
           "correction across each learner's claims; a permutation test of the same "
           "hypothesis as a robustness column. The power is each test's chance to conclude "
           "its claim at these seeds and SDs (Welch, noncentral t): for a true difference of "
           "one margin in the claimed direction, or of none for 'no difference' and 'at "
           "least as good'; '-' where the metric has no margin. A claim that does not "
           "reproduce is reported as such." + _kernels_note(evidence.kernels), ""]  # fmt: skip
    if rows:
        md += ["## Claims", ""] + _md_table(rows, COLUMNS, HEADERS) + [""]
        md += ["Why each verdict:", ""] + [f"- {r['claim']}: {r['why']}" for r in rows] + [""]
        md += ["## Supporting comparisons", ""] + _md_table(support, COLUMNS, HEADERS) + [""]
    else:
        md += ["This sweep has none of the conditions the paper's claims compare "
               "(`emorl sweep --preset paper` runs them); conditions only.", ""]  # fmt: skip
    if traces:
        md += [
            "## Claim 6 on one trace",
            "",
            "Each recorded trial's sensations, over its "
            "judged part, felt again with its own hormones and with none: the same "
            "situations, so only the hormones differ (`emorl.experiments.inertia`).",
            "",
        ]
        md += _md_table(traces, TRACE_COLUMNS, TRACE_HEADERS) + [""]
    md += ["## Conditions", ""] + _md_table(condition_rows, ccols, cheads) + [""]
    if failed:
        md += ["## Failed or missing trials", ""]
        md += [f"- {f['condition']} seed {f['seed']}: {f.get('error')}" for f in failed] + [""]
    md += ["## Figures", ""] + [f"![{n}]({FIGURES}/{n})" for n in names] + [""]
    (out / REPORT_MD).write_text("\n".join(md))

    parts = [
        "<!doctype html><html><head><meta charset='utf-8'><title>emorl report</title>",
        "<style>body{font-family:sans-serif;margin:2em}table{border-collapse:collapse}"
        "td,th{border:1px solid #ccc;padding:4px 8px;font-size:13px}</style></head><body>",
        "<h1>emorl: does the sweep reproduce the paper's claims?</h1>",
        f"<p>{html.escape(md[2])}</p>",
    ]
    if rows:
        parts += ["<h2>Claims</h2>", _html_table(rows, COLUMNS, HEADERS), "<ul>"]
        parts += [f"<li>{html.escape(r['claim'])}: {html.escape(r['why'])}</li>" for r in rows]
        parts += ["</ul><h2>Supporting comparisons</h2>", _html_table(support, COLUMNS, HEADERS)]
    else:
        parts.append(f"<p>{html.escape(md[4])}</p>")
    if traces:
        parts += ["<h2>Claim 6 on one trace</h2>",
                  _html_table(traces, TRACE_COLUMNS, TRACE_HEADERS)]  # fmt: skip
    parts += ["<h2>Conditions</h2>", _html_table(condition_rows, ccols, cheads)]
    if failed:
        parts.append("<h2>Failed or missing trials</h2><ul>")
        parts += [f"<li>{html.escape(f['condition'])} seed {f['seed']}: "
                  f"{html.escape(str(f.get('error')))}</li>" for f in failed]  # fmt: skip
        parts.append("</ul>")
    parts.append("<h2>Figures</h2>")
    parts += [f"<p><img src='{FIGURES}/{n}' style='max-width:100%'></p>" for n in names]
    parts.append("</body></html>")
    (out / REPORT_HTML).write_text("".join(parts))
    return out / REPORT_MD
