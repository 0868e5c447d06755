"""The `emorl` command: run, sweep, report and view, with options built from the configs.

Options are the fields of the config dataclasses (`--mind.controller.reward`,
`--seeds`); `--help` shows them with their docstrings (rendered by tyro).
Bad input stops with one line naming the option and what is allowed.
"""

from __future__ import annotations

import sys
from pathlib import Path

import tyro

from emorl.experiments import folders
from emorl.experiments.config import RunConfig, parse_cli, replace

USAGE = """usage: emorl COMMAND [options]

commands:
  run      one headless run of the task under the mind; writes a run folder
  sweep    conditions x seeds in batches, in parallel (local processes, serial or Ray),
           then a report
  report   the claims report (Markdown, HTML, figures) of a sweep folder
  figures  draw the figures of a run folder, or of every finished trial of a sweep
  view     browse a run or sweep folder in a web viewer (viser)
  fidelity the simulated Khepera against reference curves: a table and one figure per
           curve (exit 1 if any row misses)

`emorl COMMAND --help` lists the options of a command."""


def run_command(args: list[str]) -> None:
    from emorl.experiments.run import run

    if "-h" in args or "--help" in args:
        tyro.cli(RunConfig, args=["--help"], prog="emorl run")
    config = replace(RunConfig(), parse_cli(args, RunConfig, "run"))
    viewers = []
    on_start = None
    if config.view:
        from emorl.viewer import launch_background

        def on_start(folder: Path) -> None:
            viewers.append(launch_background(folder))

    folder = run(config, on_start=on_start)
    print(f"run folder: {folder}")
    for viewer in viewers:  # the viewer outlives the run: keep serving until Ctrl-C
        print("viewer still serving; Ctrl-C to stop")
        try:
            viewer.wait()
        except KeyboardInterrupt:
            viewer.terminate()


def sweep_command(args: list[str]) -> None:
    from emorl.experiments.sweep import SweepConfig, sweep

    if "-h" in args or "--help" in args:
        tyro.cli(SweepConfig, args=["--help"], prog="emorl sweep")
    spec = replace(SweepConfig(), parse_cli(args, SweepConfig, "sweep"))
    root = sweep(spec)
    print(f"sweep folder: {root}")
    if spec.report:
        print(f"report: {root / 'report.md'}")


def report_command(args: list[str]) -> None:
    from emorl.experiments.report import report

    if not args or args[0] in ("-h", "--help"):
        print("usage: emorl report SWEEP_FOLDER [--out FOLDER]")
        return
    root, rest, out = Path(args[0]), list(args[1:]), None
    if args[0].startswith("--"):
        raise ValueError(f"{args[0]}: the sweep folder comes first (emorl report SWEEP [--out F])")
    while rest:
        option = rest.pop(0)
        if option != "--out":
            raise ValueError(f"unknown option {option!r} (emorl report SWEEP [--out FOLDER])")
        if not rest or rest[0].startswith("--"):
            raise ValueError("option --out needs a folder (emorl report SWEEP --out FOLDER)")
        out = Path(rest.pop(0))
    if not (root / folders.SWEEP_FILE).is_file():
        raise ValueError(f"{root}: not a sweep folder (no sweep.json); run emorl sweep first")
    print(f"report: {report(root, out)}")


def figures_command(args: list[str]) -> None:
    from emorl.experiments.figures import draw
    from emorl.experiments.results import load_results

    if len(args) != 1 or args[0] in ("-h", "--help"):
        print("usage: emorl figures RUN_OR_SWEEP_FOLDER")
        return
    root = Path(args[0])
    if (root / folders.SWEEP_FILE).is_file():
        runs = [root / r["folder"] for r in load_results(root) if "summary" in r]
    elif (root / folders.SUMMARY_FILE).is_file():
        runs = [root]
    else:
        raise ValueError(f"{root}: neither a finished run folder nor a sweep folder")
    for folder in runs:
        draw(folder)
    print(f"figures of {len(runs)} run(s) drawn")


def view_command(args: list[str]) -> None:
    from emorl.viewer.cli import main as view_main

    view_main(args)


def fidelity_command(args: list[str]) -> None:
    from emorl.world.fidelity import main as fidelity_main

    sys.exit(fidelity_main(args))


COMMANDS = {
    "run": run_command,
    "sweep": sweep_command,
    "report": report_command,
    "figures": figures_command,
    "view": view_command,
    "fidelity": fidelity_command,
}


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ("-h", "--help"):
        print(USAGE)
        return
    command, rest = argv[0], argv[1:]
    if command not in COMMANDS:
        sys.exit(f"emorl: unknown command {command!r}; choose one of: {', '.join(COMMANDS)}")
    from emorl.experiments.run import TrialFailed

    try:
        COMMANDS[command](rest)
    except KeyboardInterrupt:  # Ctrl-C outside a run's loop (a run keeps its partial summary)
        sys.exit(f"emorl {command}: interrupted; what finished is kept, and a rerun resumes")
    except BrokenPipeError:  # `emorl run --help | head`: the reader left; nothing to say
        sys.stderr.close()
        sys.exit(1)
    except MemoryError:
        sys.exit(
            f"emorl {command}: out of memory: lower --chunk-rows, --mind.learner.replay-size,"
            " --mind.learner.hidden-units or the batch size"
        )
    except (ValueError, OSError, TrialFailed) as err:  # one line, nothing written is lost
        message = " ".join(str(err).split()) or type(err).__name__
        sys.exit(f"emorl {command}: {message}")


if __name__ == "__main__":
    main()
