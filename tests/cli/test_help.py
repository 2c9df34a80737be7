"""Every ``embryo`` help page ends with examples that parse, and a usage error is one line."""

from __future__ import annotations

import argparse
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from toolkit.cli.main import parser
from toolkit.cli.usage import example_lines

ROOT = Path(__file__).resolve().parents[2]


def subparsers(p: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """``p``'s subcommands, their subcommands and so on, by their words after ``embryo``."""
    found: dict[str, argparse.ArgumentParser] = {}
    for action in p._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, child in action.choices.items():
                found[name] = child
                found.update({f"{name} {k}": v for k, v in subparsers(child).items()})
    return found


PARSERS = {"": parser(), **subparsers(parser())}


def test_every_command_is_walked():
    top = set(PARSERS) - {""}
    assert {"grow", "evolve", "build", "run", "fragments select", "pca fit",
            "pca sample", "export bids", "web", "serve"} <= top
    assert len([n for n in top if " " not in n]) == 20


@pytest.mark.parametrize("words", sorted(PARSERS), ids=lambda w: w or "embryo")
def test_help_ends_with_examples_that_parse(words, capsys):
    p = PARSERS[words]
    assert p.epilog and p.epilog.startswith("examples:"), f"embryo {words}: no examples"
    lines = example_lines(p.epilog)
    assert 1 <= len(lines) <= 3
    text = p.format_help()
    assert text.rstrip().endswith(lines[-1]), "the examples are not the end of --help"
    for line in lines:
        argv = shlex.split(line)
        assert argv[0] == "embryo", line
        args = parser().parse_args(argv[1:])  # a usage error would exit here
        named = [args.command, *(getattr(args, k) for k in ("action", "verb")
                                 if getattr(args, k, None))]
        # a command's examples run it (a command with verbs: one of its verbs)
        assert named[:len(words.split())] == words.split(), f"{line!r} is not embryo {words}"
    assert capsys.readouterr().err == ""


def test_the_study_script_has_examples_too():
    done = subprocess.run([sys.executable, str(ROOT / "experiments" / "category_learning" /
                                               "run.py"), "--help"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "examples:\n  run.py --participant P01" in done.stdout


@pytest.mark.parametrize(("argv", "prog"), [
    ([], "embryo"), (["frobnicate"], "embryo"), (["-q", "-v", "grow"], "embryo"),
    (["grow"], "embryo grow"), (["grow", "--out", "e.obj", "--seed", "x"], "embryo grow"),
    (["grow", "--out", "e.obj", "--no-such-option"], "embryo"),
    (["fragments"], "embryo fragments"), (["fragments", "select"], "embryo fragments select"),
    (["pca", "sample", "s.npz", "--out", "o"], "embryo pca sample"),
], ids=lambda a: " ".join(a) if isinstance(a, list) else "")
def test_a_usage_error_is_one_line_and_exit_2(cli, argv, prog):
    status, out, err = cli(*argv)
    assert status == 2 and out == ""
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"{prog}: error: "), lines[0]
    assert lines[0].endswith(f"(see {prog} --help)"), lines[0]
