"""The `emorl` command: run, sweep, report and view, with options built from the configs."""

from __future__ import annotations

import sys

import tyro

from emorl.experiments.config import RunConfig, parse_cli, replace


def run_command(config: RunConfig) -> None:
    """Run the foraging task under the mind, headless, and write a run folder."""
    from emorl.experiments.run import run

    folder = run(config)
    print(f"run folder: {folder}")


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    commands = {"run": run_command}
    if not argv or argv[0] not in commands:
        if argv and argv[0] in ("-h", "--help"):
            print("usage: emorl {run} [options]   (emorl run --help lists every option)")
            return
        got = argv[0] if argv else "nothing"
        sys.exit(f"emorl: unknown command {got!r}; choose one of: {', '.join(commands)}")
    command, rest = argv[0], argv[1:]
    try:
        if command == "run":
            if "-h" in rest or "--help" in rest:
                tyro.cli(RunConfig, args=["--help"], prog="emorl run")
            run_command(replace(RunConfig(), parse_cli(rest, RunConfig)))
    except (ValueError, OSError) as err:  # bad input: one line, nothing written is lost
        message = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        sys.exit(f"emorl {command}: {message}")


if __name__ == "__main__":
    main()
