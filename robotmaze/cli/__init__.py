"""The `robotmaze` command line.

Every sub-command runs headless. Bad input (a missing or contract-breaking robot file,
an invalid sequence, a bad number) ends with one line on stderr and exit status 2; the
handling is here, once, for every command. `tools` holds the commands that drive, record,
train and analyse one thing; `experiments` those that run many (experiments 1 and 2,
robustness, the study); `arguments` the argument types and groups they share.
`scripts/experiment1.py` and the like are thin entry points into `main`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from robotmaze.cli import experiments, tools
from robotmaze.errors import UsageError

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as shells report it.


def build_parser() -> argparse.ArgumentParser:
    """The parser of every sub-command."""
    parser = argparse.ArgumentParser(
        prog="robotmaze",
        description="A physically simulated reproduction of 'From implicit learning to "
        "explicit representations' (reservoir computing in an 8-maze).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add_parser in (*tools.PARSERS, *experiments.PARSERS):
        add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `robotmaze` console script (and of the scripts in `scripts/`)."""
    args = build_parser().parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except UsageError as error:
        print(f"robotmaze {args.command}: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"robotmaze {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
