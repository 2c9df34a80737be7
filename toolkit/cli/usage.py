"""The argument parser every ``embryo`` command uses: one-line usage errors, help with examples.

:class:`Parser` is the top-level parser's class, and so (argparse passes it on) the class of
every subcommand's parser, and of theirs: a usage error is one line on stderr,
``embryo grow: error: ...``, and exit status 2, like every other bad input. Its help keeps an
epilog's lines as written (the ``examples:`` that :func:`examples` makes) and wraps the rest.
"""

from __future__ import annotations

import argparse
from typing import Any, NoReturn


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Keeps text that has line breaks as written (an epilog of examples); wraps the rest."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        if "\n" in text:
            return super()._fill_text(text, width, indent)
        return argparse.HelpFormatter._fill_text(self, text, width, indent)


class Parser(argparse.ArgumentParser):
    """An :class:`argparse.ArgumentParser` whose usage errors are one line and exit status 2.

    Its subparsers are of this class too, and format their help with :class:`HelpFormatter`.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        """Print ``PROG: error: MESSAGE`` (and where the options are) on stderr; exit 2."""
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def examples(*lines: str) -> str:
    """An ``examples:`` epilog of command lines, one an indented line, for ``--help``.

    Parameters
    ----------
    *lines : str
        Whole command lines, each starting with ``embryo``; every one must parse.

    Returns
    -------
    str
        ``"examples:\\n  LINE\\n  LINE..."``.
    """
    return "examples:\n" + "\n".join(f"  {line}" for line in lines)


def example_lines(epilog: str | None) -> list[str]:
    """The command lines of an epilog that :func:`examples` made (none if it has none).

    Parameters
    ----------
    epilog : str or None
        A parser's epilog.

    Returns
    -------
    list of str
        The lines after ``examples:``, stripped of their indent.
    """
    if not epilog or "examples:" not in epilog:
        return []
    tail = epilog.split("examples:", 1)[1]
    return [line.strip() for line in tail.splitlines() if line.strip()]
