"""Entry point of the ``embryo`` command.

Each subcommand module has ``add_parser(subparsers)`` and ``run(args) -> int``. Bad input
(an :class:`~toolkit.errors.InputError`, or a file that cannot be read or written) prints one
line on stderr and exits with status 2; argparse's own usage errors exit 2 as well. An output
that would be unsound (:class:`~toolkit.errors.UnsoundOutputError`) is not written: one line,
exit status 1.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from toolkit import __version__
from toolkit.cli import (
    analyze,
    assign,
    build,
    check,
    demo,
    evolve,
    fragments,
    grow,
    morph,
    pca,
    render,
    run,
    select,
    similarity,
    verify,
)
from toolkit.cli import print as print_
from toolkit.errors import ToolkitError, UnsoundOutputError

COMMANDS = (demo, grow, evolve, select, similarity, morph, pca, print_, render, check, build,
            verify, assign, run, fragments, analyze)


def parser() -> argparse.ArgumentParser:
    """The full argument parser (also used to document the command)."""
    top = argparse.ArgumentParser(
        prog="embryo",
        description="Grow digital embryos and build object categories and stimuli for "
                    "perception research.",
    )
    top.add_argument("--version", action="version", version=f"embryo-toolkit {__version__}")
    sub = top.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in COMMANDS:
        module.add_parser(sub)
    return top


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    args = parser().parse_args(argv)
    return guarded(f"embryo {args.command}", lambda: int(args.run(args)))


def guarded(prog: str, call: Callable[[], int]) -> int:
    """``call()``, with bad input reported as one line on stderr and exit status 2 (an
    unsound output withheld: one line and exit status 1)."""
    try:
        return call()
    except UnsoundOutputError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 1
    except ToolkitError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        target = f": {exc.filename}" if getattr(exc, "filename", None) else ""
        print(f"{prog}: error: {exc.strerror or exc}{target}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130

if __name__ == "__main__":
    sys.exit(main())
