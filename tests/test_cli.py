"""The CLI contract: --help everywhere, exit 2 with one line for user errors, no traceback."""

from __future__ import annotations

import subprocess
import sys

import pytest

from vids.cli import COMMANDS, main


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "vids", *args], capture_output=True, text=True)


def test_every_registered_command_exists_and_has_help(capsys):
    for name in COMMANDS:
        with pytest.raises(SystemExit) as ex:
            main([name, "--help"])
        assert ex.value.code == 0, name
        assert "usage: vids " + name in capsys.readouterr().out


USER_ERRORS = [
    (["evaluate", "--model", "nope.vids", "x.csv", "-o", "r.json"], "nope.vids"),
    (["detect", "--model", "nope.vids", "x.csv", "-o", "v.csv"], "nope.vids"),
    (["train", "missing.csv", "-o", "m.vids"], "missing.csv"),
    (["simulate", "-o", "s.csv", "--attack", "dos-teleport:everything"], "dos-teleport"),
    (["simulate", "-o", "s.csv", "--scenario", "moon"], "moon"),
    (["frobnicate"], "invalid choice"),
]


def _one_line(err: str, words: str) -> None:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert words in lines[0]
    assert "Traceback" not in err


@pytest.mark.parametrize("args, words", USER_ERRORS)
def test_user_errors_exit_2_with_one_line(tmp_path, monkeypatch, capsys, args, words):
    monkeypatch.chdir(tmp_path)
    try:
        code = main(args)
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    assert code == 2
    _one_line(capsys.readouterr().err, words)


@pytest.mark.parametrize("args, words", [USER_ERRORS[1], USER_ERRORS[-1]])
def test_user_errors_exit_2_as_a_process(tmp_path, args, words):
    """The same through the real entry point (``python -m vids``): exit status and stderr as a shell sees them."""
    proc = subprocess.run([sys.executable, "-m", "vids", *args], capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    _one_line(proc.stderr, words)


def test_every_command_of_the_readme_tour_parses():
    """Each `vids ...` line of the README's tour is accepted by the real parser (no stale option)."""
    import re
    import shlex
    from pathlib import Path

    from vids.cli import build_parser

    text = Path(__file__).resolve().parents[1].joinpath("README.md").read_text()
    tour = text.split("## A tour of the CLI", 1)[1].split("```", 2)[1]
    lines = [re.sub(r"\s+#.*$", "", ln).strip() for ln in tour.replace("\\\n", " ").splitlines()]
    commands = [ln.split(";")[-1].strip() if "for seed" in ln else ln for ln in lines]
    commands = [c.replace("$seed", "1").replace("; done", "") for c in commands if c.lstrip().startswith("vids ")]
    assert len(commands) >= 15
    parser = build_parser()
    for c in commands:
        args = parser.parse_args(shlex.split(c)[1:])
        if getattr(args, "replay", None):
            assert args.car or args.mapping, c  # the replayed log must be decoded


def test_every_registered_command_is_offered_and_a_missing_module_is_not_hidden(monkeypatch):
    import vids.cli as cli

    help_text = cli.build_parser().format_help()
    assert all(name in help_text for name in cli.COMMANDS)
    monkeypatch.setitem(cli.COMMANDS, "ghost", "vids.commands.no_such_command")
    with pytest.raises(ModuleNotFoundError):
        cli.build_parser()
