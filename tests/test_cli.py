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


@pytest.mark.parametrize(
    "args, words",
    [
        (["evaluate", "--model", "nope.vids", "x.csv", "-o", "r.json"], "nope.vids"),
        (["detect", "--model", "nope.vids", "x.csv", "-o", "v.csv"], "nope.vids"),
        (["train", "missing.csv", "-o", "m.vids"], "missing.csv"),
        (["simulate", "-o", "s.csv", "--attack", "dos-teleport:everything"], "dos-teleport"),
        (["simulate", "-o", "s.csv", "--scenario", "moon"], "moon"),
        (["frobnicate"], "invalid choice"),
    ],
)
def test_user_errors_exit_2_with_one_line(tmp_path, args, words):
    proc = subprocess.run([sys.executable, "-m", "vids", *args], capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert words in lines[0]
    assert "Traceback" not in proc.stderr
