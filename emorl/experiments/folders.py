"""What a run folder and a sweep folder hold: every file name, in one place.

A run folder (one trial)::

    run-0-20260101-120000/
        config.json      the full resolved config
        metadata.json    versions, numeric kernels, model hash, seed, batch
        model.xml        the run's world, flattened (the viewer rebuilds the scene from it)
        status.json      {"state": "running" | "finished" | "failed", "rows", "error", ...}
        rollout/         part-00000.parquet, part-00001.parquet ... while the run is going
        rollout.parquet  the merged rollout, once the run finished
        summary.json     the metrics per simulated hour and the learning curve
        timing.json      wall-clock figures (kept out of summary.json, which is reproducible)
        figures/         PNG figures, drawn at the end or later (`emorl figures`)

A sweep folder::

    sweeps/paper/
        sweep.json       the spec, the conditions and the trial list
        trials/<condition>/seed-<n>/   one run folder per trial
        report.md, report.html, figures/

Standard library only: the viewer waits on these files before it loads numpy or MuJoCo.
"""

CONFIG_FILE = "config.json"
METADATA_FILE = "metadata.json"
MODEL_FILE = "model.xml"
STATUS_FILE = "status.json"
PARTS_DIR = "rollout"
PART_NAME = "part-{index:05d}.parquet"
PART_GLOB = "part-*.parquet"
PART_PATTERN = r"^part-(\d+)\.parquet$"
ROLLOUT_FILE = "rollout.parquet"
SUMMARY_FILE = "summary.json"
TIMING_FILE = "timing.json"
FIGURES_DIR = "figures"

SWEEP_FILE = "sweep.json"
TRIALS_DIR = "trials"
REPORT_MD = "report.md"
REPORT_HTML = "report.html"

STATE_RUNNING = "running"
STATE_FINISHED = "finished"
STATE_FAILED = "failed"
RUN_STATES = (STATE_RUNNING, STATE_FINISHED, STATE_FAILED)
