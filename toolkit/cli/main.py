"""Entry point of the ``embryo`` command.

Each subcommand module has ``add_parser(subparsers)`` and ``run(args) -> int``. Bad input
(an :class:`~toolkit.errors.InputError`, or a file that cannot be read or written) prints one
line on stderr and exits with status 2; a usage error (an unknown option, a missing argument)
is one line and exit status 2 as well (:class:`toolkit.cli.usage.Parser`). An output that
would be unsound (:class:`~toolkit.errors.UnsoundOutputError`) is not written: one line, exit
status 1.

``embryo -q COMMAND`` (quiet) prints no progress bars and no informational lines, only errors;
``embryo -v COMMAND`` (verbose) adds detail lines on stderr: the toolkit, Python and CPUs,
each stage's time, the command's time and exit status (:mod:`toolkit.progress`). The two
flags go before the subcommand.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from collections.abc import Callable, Sequence

from toolkit import __version__
from toolkit.cli import (
    analyze,
    assign,
    build,
    check,
    demo,
    evolve,
    export,
    fragments,
    grow,
    morph,
    pca,
    render,
    report,
    run,
    select,
    serve,
    similarity,
    verify,
    web,
)
from toolkit.cli import print as print_
from toolkit.cli.usage import Parser, examples
from toolkit.errors import ShortfallError, ToolkitError, UnsoundOutputError
from toolkit.progress import ENV, QUIET, VERBOSE, detail, set_verbosity

COMMANDS = (demo, grow, evolve, select, similarity, morph, pca, print_, render, check, build,
            verify, report, assign, run, web, serve, fragments, analyze, export)


def parser() -> argparse.ArgumentParser:
    """The full argument parser (also used to document the command).

    Returns
    -------
    argparse.ArgumentParser
        A :class:`~toolkit.cli.usage.Parser` with a subparser per command of
        :data:`COMMANDS`.
    """
    top = Parser(
        prog="embryo",
        description="Grow digital embryos and build object categories and stimuli for "
                    "perception research. Run 'embryo COMMAND --help' for a command's "
                    "options and examples; -q and -v go before the command.",
        epilog=examples("embryo grow --seed 7 --out e.obj",
                        "embryo -q evolve stimuli/recipes/figure3.toml --out lineage/",
                        "embryo -v build stimuli/recipes/pilot.toml --out stimuli/sets/pilot"))
    top.add_argument("--version", action="version", version=f"embryo-toolkit {__version__}")
    noise = top.add_mutually_exclusive_group()
    noise.add_argument("-q", "--quiet", dest="verbosity", action="store_const", const=QUIET,
                       default=None, help="no progress bars or informational lines; errors "
                                          "still go to stderr with their exit status")
    noise.add_argument("-v", "--verbose", dest="verbosity", action="store_const",
                       const=VERBOSE, help="add detail lines on stderr: timings, the toolkit "
                                           "and Python, the exit status")
    sub = top.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in COMMANDS:
        module.add_parser(sub)
    return top


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments after ``embryo`` (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        0 on success, 1 for a result that is not sound, complete or printable (each command
        says which), 2 for bad input, 130 when interrupted.
    """
    args = parser().parse_args(argv)
    prog = f"embryo {args.command}"
    inherited = os.environ.get(ENV)
    if args.verbosity is not None:  # otherwise keep the level of the process that started us
        set_verbosity(args.verbosity)
    try:
        start = time.monotonic()
        detail(f"{prog}: embryo-toolkit {__version__}, Python {platform.python_version()} "
               f"({sys.executable}), {os.cpu_count()} CPUs")
        status = guarded(prog, lambda: int(args.run(args)))
        detail(f"{prog}: exit status {status} after {time.monotonic() - start:.1f} s")
        return status
    finally:
        if inherited is None:
            os.environ.pop(ENV, None)
        else:
            os.environ[ENV] = inherited


def guarded(prog: str, call: Callable[[], int]) -> int:
    """``call()``, with bad input reported as one line on stderr and exit status 2 (an
    unsound output, or one short of its target, withheld: one line and exit status 1).

    Parameters
    ----------
    prog : str
        The command's name, which starts each error line (``embryo grow``).
    call : callable
        The command; returns its exit status.

    Returns
    -------
    int
        ``call()``'s status, or 2, 1 or 130 as above.
    """
    try:
        return call()
    except (UnsoundOutputError, ShortfallError) as exc:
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
