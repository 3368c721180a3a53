"""Entry point of the `dyadbot` command.

Each command module exposes `register(subparsers)`, which adds its sub-commands and sets
`func` on each: `func(args) -> int` returns the exit code. Errors a user can cause
(`dyadbot.errors.InputError`) are printed as one line and exit with code 2.
"""

from __future__ import annotations

import argparse
import sys
import warnings

from dyadbot import __version__
from dyadbot.cli import (
    bus_commands,
    corpus_commands,
    data_commands,
    evaluate_commands,
    generate_commands,
    live_commands,
    replay_commands,
    train_commands,
    view_commands,
)
from dyadbot.errors import InputError

# Modules that contribute sub-commands, in the order they appear in `dyadbot --help`. Each
# imports only what building its parser needs; the work is imported when a command runs.
COMMAND_MODULES = (replay_commands, view_commands, bus_commands, corpus_commands, data_commands,
                   train_commands, generate_commands, evaluate_commands, live_commands)

EXIT_INPUT = 2
EXIT_INTERRUPTED = 130


class _Parser(argparse.ArgumentParser):
    """argparse, but usage errors are one line plus a hint, with exit code 2."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(EXIT_INPUT, f"error: {self.prog}: {message} (see `{self.prog} --help`)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="dyadbot",
        description="Two tabletop robots hold a conversation with their bodies.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Example: dyadbot demo -o demo_out   (see `dyadbot COMMAND --help`)",
    )
    parser.add_argument("--version", action="version", version=f"dyadbot {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for module in COMMAND_MODULES:
        module.register(sub)
    return parser


def _print_note(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings (importer notes, etc.) become one `note:` line each on stderr."""
    print(f"note: {message}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    warnings.showwarning = _print_note
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_INPUT
    try:
        return int(args.func(args) or 0)
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
