"""The `touchability` command line: one subcommand per module in reports/commands/.

Each command is a dataclass whose field docstrings are its `--help`; its `run()` returns the exit code.
Command modules import only light things at top level so that `touchability --help` stays fast; the heavy
libraries (OpenCV, Open3D, pycolmap, scikit-fuzzy) are imported inside `run()`.

Exit codes: 0 success, 1 some work failed (a batch with a broken dataset), 2 bad input or usage.
"""
from __future__ import annotations

import importlib
import os
import sys

import tyro

# name -> "module:attribute". The attribute is a command dataclass (or an Annotated union of them for a
# command with sub-actions). Add a line here when a command lands.
COMMANDS: dict[str, str] = {
    "run": "reports.commands.run:Run",
    "reconstruct": "reports.commands.reconstruct:Reconstruct",
    "calibrate": "reports.commands.calibrate:Calibrate",
    "render-scenes": "reports.commands.render_scenes:RenderScenes",
    "render-world": "reports.commands.render_world:RenderWorld",
    "score": "reports.commands.score:Score",
    "fis": "reports.commands.fis:Fis",
    "study": "reports.commands.study:Study",
    "pds": "reports.commands.pds:Pds",
}


def _input_error_types() -> tuple[type[BaseException], ...]:
    """The exceptions that mean 'the user's input is wrong' (exit 2, one clear line, no traceback)."""
    from datasets.errors import DatasetError
    from fuzzy.errors import FuzzyInputError
    from pipeline.errors import PipelineError

    return (DatasetError, FuzzyInputError, PipelineError)


def _load(name: str, spec: str):
    """The command's constructor, annotated as the subcommand `name`. A command with sub-actions is a Union of
    dataclasses, whose docstring would be typing's: its module's DESCRIPTION is its help line instead."""
    from typing import Annotated, Any

    module_name, attribute = spec.split(":")
    module = importlib.import_module(module_name)
    constructor = getattr(module, attribute)
    description = constructor.__doc__ if isinstance(constructor, type) else getattr(module, "DESCRIPTION", None)
    return Annotated[Any, tyro.conf.subcommand(name=name, constructor=constructor, description=description)]


def main(argv: list[str] | None = None) -> int:
    from typing import Union

    try:
        command = tyro.cli(  # --help prints here, so a reader going away (`--help | head`) is handled below too
            Union[tuple(_load(name, spec) for name, spec in COMMANDS.items())],  # noqa: UP007 (a runtime Union)
            prog="touchability",
            description="Which rocks can the rover's arm touch? Reconstruct, segment, size and rank science targets.",
            args=argv,
        )
        code = command.run()
    except _input_error_types() as error:
        print(f"touchability: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("touchability: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (`touchability fis import F | head`): stop quietly. Python flushes stdout again at
        # exit, so point it at devnull first, as the Python docs advise (signal module, "Note on SIGPIPE").
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1
    return int(code or 0)


if __name__ == "__main__":
    sys.exit(main())
