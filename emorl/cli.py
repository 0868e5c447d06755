"""The `emorl` command: run, sweep, report, figures, view and fidelity.

One tyro parser reads every command: the options of `run` are the fields of `RunConfig`
(`--mind.controller.reward`), those of `sweep` the fields of `SweepConfig`, and so on;
`--help` shows them with their docstrings. Bad input stops with one line naming the
option and what is allowed (`emorl.options`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import re
import signal
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated, Any, Union

import tyro

from emorl.options import field_paths, parse

PROG = "emorl"
DESCRIPTION = (
    "The experiments of Gadanho and Hallam on emotions in robot learning, in MuJoCo."
    " `emorl COMMAND --help` lists a command's options."
)


@dataclasses.dataclass(frozen=True)
class ReportOptions:
    """The claims report (Markdown, HTML, figures) of a sweep folder or its data file."""

    sweep: tyro.conf.Positional[tuple[Path, ...]]
    """A sweep folder (written by emorl sweep), or a data file written by --data: the same
    report, byte for byte, without the sweep's folders. Several: the parts of one sweep run
    by seed range (--first-seed), merged."""
    out: Path | None = None
    """Folder for report.md, report.html and the figures; default: the sweep folder (the
    first data file's folder)."""
    data: Path | None = None
    """Also write the sweep's compact data file here (every trial's summary, the failed
    trials, claim 6's counts on the recorded ones), from which the report rebuilds; of
    several parts, their merge."""


@dataclasses.dataclass(frozen=True)
class FiguresOptions:
    """Draw the figures of a run folder, or of every finished trial of a sweep."""

    folder: tyro.conf.Positional[Path]
    """A finished run folder, or a sweep folder."""


def commands() -> tuple[Any, dict[type, Any]]:
    """The subcommands as one tyro union (each a config dataclass and its defaults), and
    each command's handler by the type of its parsed options."""
    from emorl.experiments.config import RunConfig
    from emorl.experiments.sweep import SweepConfig
    from emorl.viewer.cli import ViewOptions
    from emorl.world.fidelity import FidelityOptions

    def sub(name: str, kind: type, default: Any = None, about: str = "") -> Any:
        return Annotated[kind, tyro.conf.subcommand(name, default=default, description=about)]

    union = Union[  # noqa: UP007 -- tyro reads the subcommands from a typing.Union
        sub("run", RunConfig, RunConfig(), "One headless run; writes a run folder."),
        sub("sweep", SweepConfig, SweepConfig(), "Conditions x seeds in batches, then a report."),
        sub("report", ReportOptions, about=ReportOptions.__doc__),
        sub("figures", FiguresOptions, about=FiguresOptions.__doc__),
        sub("view", ViewOptions, about=ViewOptions.__doc__),
        sub("fidelity", FidelityOptions, FidelityOptions(), FidelityOptions.__doc__),
    ]
    handlers = {
        RunConfig: run_command,
        SweepConfig: sweep_command,
        ReportOptions: report_command,
        FiguresOptions: figures_command,
        ViewOptions: view_command,
        FidelityOptions: fidelity_command,
    }
    return union, handlers


UNKNOWN = re.compile(r"unknown option (--[\w.\-]+)(?:=(.*))?(?:; .*)?")
"""`options.one_line`'s words for an option the command does not have."""


def misplaced_setting(message: str, args: list[str]) -> str:
    """A trial's setting given to the other command, in the words the right one takes:
    `emorl sweep --duration 3` is `--set duration=3`, and `emorl run --set duration=3` is
    `--duration 3`. (tyro would only name the other command's option.)"""
    from emorl.experiments.config import RunConfig
    from emorl.experiments.sweep import SWEEP_OWNED

    found = UNKNOWN.fullmatch(message)
    if not found or not args:
        return message
    option, inline = found.groups()
    after = args.index(option) + 1 if option in args else len(args)
    value = inline if inline is not None else (args[after] if after < len(args) else "VALUE")
    fields = field_paths(RunConfig)
    path = option[2:].replace("-", "_")
    if args[0] == "sweep" and path in fields:
        if path in SWEEP_OWNED:
            return f"unknown option {option}; {SWEEP_OWNED[path]}"
        return f"unknown option {option}; a trial's setting goes in --set: --set {path}={value}"
    name, _, setting = value.partition("=")
    if args[0] == "run" and option == "--set" and name in fields:
        return f"unknown option --set; {PROG} run takes it as --{name.replace('_', '-')} {setting}"
    return message


def run_command(config: Any) -> None:
    from emorl.experiments.run import run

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


def sweep_command(spec: Any) -> None:
    from emorl.experiments.sweep import sweep

    root = sweep(spec)
    print(f"sweep folder: {root}")
    if spec.report:
        print(f"report: {root / 'report.md'}")


def report_command(options: ReportOptions) -> None:
    from emorl.experiments import folders
    from emorl.experiments.report import (
        ReportConfig,
        gather_parts,
        is_data_file,
        report,
        write_data,
    )

    sources = list(dict.fromkeys(options.sweep))
    if not sources:
        raise ValueError("no sweep given: name a sweep folder or a report data file")
    for source in sources:
        if not source.is_file() and not (source / folders.SWEEP_FILE).is_file():
            raise ValueError(
                f"{source}: not a sweep folder (no sweep.json) nor a report data file; run"
                " emorl sweep first"
            )
    if options.data is not None:
        if len(sources) == 1 and sources[0].is_file():
            raise ValueError(f"--data {options.data}: {sources[0]} is already a data file")
        if options.data.exists() and not options.data.is_file():
            raise ValueError(f"--data {options.data}: exists and is not a file; name a file")
        if options.data.exists() and not is_data_file(options.data):
            raise ValueError(
                f"--data {options.data}: exists and is not a report data file; name a new file"
            )
        if options.data.resolve() in {s.resolve() for s in sources}:
            raise ValueError(f"--data {options.data}: is one of the parts; name a new file")
        evidence = gather_parts(sources, ReportConfig())
        named = " ".join(s.name for s in sources)
        command = f"emorl report {named} --data {options.data.name}"
        print(f"data: {write_data(evidence, options.data, command, ReportConfig())}")
    print(f"report: {report(sources, options.out)}")


def figures_command(options: FiguresOptions) -> None:
    from emorl.experiments import folders
    from emorl.experiments.figures import draw
    from emorl.experiments.results import load_results

    root = options.folder
    skipped = []
    if (root / folders.SWEEP_FILE).is_file():
        results = load_results(root)
        runs = [root / r["folder"] for r in results if "summary" in r]
        skipped = [r for r in results if "summary" not in r]
    elif (root / folders.SUMMARY_FILE).is_file():
        runs = [root]
    else:
        raise ValueError(f"{root}: neither a finished run folder nor a sweep folder")
    for folder in runs:
        draw(folder)
    print(f"figures of {len(runs)} run(s) drawn")
    broken = [r for r in skipped if r.get("error", "").startswith("broken trial")]
    for r in broken:
        print(f"skipped {root / r['folder']}: {r['error']}")
    if len(skipped) > len(broken):
        print(f"skipped {len(skipped) - len(broken)} trial(s) not finished")


def view_command(options: Any) -> None:
    from emorl.viewer.cli import view

    view(options)


def fidelity_command(options: Any) -> None:
    from emorl.world.fidelity import main as fidelity_main

    sys.exit(fidelity_main(options))


@contextlib.contextmanager
def _kill_stops_like_ctrl_c(wanted: bool) -> Iterator[None]:
    """`kill` (SIGTERM) stops a run, a sweep or a clip's render as Ctrl-C does: a run keeps
    its rows and says where it stopped, instead of dying with its status left at
    "running"; a clip leaves no unfinished file. Other commands keep the default (they die
    by the signal)."""
    if not wanted or threading.current_thread() is not threading.main_thread():
        yield  # signal handlers belong to the main thread
        return

    def stop(signum, frame):
        signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a second SIGTERM kills at once
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        yield
    finally:
        if previous is not None:  # None: a handler installed outside Python
            signal.signal(signal.SIGTERM, previous)


def main(argv: list[str] | None = None) -> None:
    """`emorl COMMAND [options]`: parse, run the command; every failure is one line."""
    argv = sys.argv[1:] if argv is None else list(argv)
    name = f"{PROG} {argv[0]}" if argv and not argv[0].startswith("-") else PROG
    from emorl.experiments.run import TrialFailed

    clip = False
    try:
        union, handlers = commands()
        options = parse(union, argv, prog=PROG, description=DESCRIPTION, hint=misplaced_setting)
        handler = handlers[type(options)]
        clip = handler is view_command and options.video is not None
        with _kill_stops_like_ctrl_c(handler in (run_command, sweep_command) or clip):
            handler(options)
    except KeyboardInterrupt:  # Ctrl-C outside a run's loop (a run keeps its partial summary)
        kept = "no clip was written" if clip else "what finished is kept, and a rerun resumes"
        sys.exit(f"{name}: interrupted; {kept}")
    except BrokenPipeError:  # `emorl run --help | head`: the reader left; nothing to say
        sys.stderr.close()
        sys.exit(1)
    except MemoryError as err:  # a size refused up front says which; numpy's says nothing
        known = " ".join(str(err).split())
        sys.exit(
            f"{name}: out of memory: {known}"
            if known.startswith(("mind.", "--"))
            else f"{name}: out of memory: lower --chunk-rows, --mind.learner.replay-size,"
            " --mind.learner.hidden-units or the batch size"
        )
    except (ValueError, OSError, TrialFailed) as err:  # one line, nothing written is lost
        message = " ".join(str(err).split()) or type(err).__name__
        sys.exit(f"{name}: {message}")


if __name__ == "__main__":
    main()
