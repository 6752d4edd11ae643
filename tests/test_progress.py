"""Progress bars: nothing on a pipe, the same results and output lines with a bar forced on."""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd
import pytest

import vids.ingest.readers as readers
from vids.cli import main
from vids.errors import InputError
from vids.commands.fleet import BatchReport
from vids.ingest import ingest_log
from vids.pipeline.training import _load
from vids.progress import progress_bar
from vids.simulate import simulate

I3 = Path(__file__).parent / "data" / "tum_i3_excerpt.csv.gz"
ROWS = [{"vehicle": "a", "error": ""}, {"vehicle": "b", "error": "broken"}]


class Stderr:
    """What the test wrote on stderr (captured: not a terminal)."""

    def __init__(self, capsys):
        self.capsys, self.text = capsys, ""

    def getvalue(self) -> str:
        assert not sys.stderr.isatty()
        self.text += self.capsys.readouterr().err
        return self.text


@pytest.fixture
def stderr(capsys):
    """stderr, captured (so not a terminal)."""
    return Stderr(capsys)


def test_bar_is_quiet_off_a_terminal_unless_forced(stderr):
    with progress_bar(3, "quiet") as bar:
        bar.update(3)
    assert stderr.getvalue() == ""
    with progress_bar(3, "forced", enabled=True, unit="row") as bar:
        bar.update(3)
    assert "forced" in stderr.getvalue()  # a forced bar on a non-terminal works


def test_fleet_report_without_a_bar_keeps_the_batch_lines(stderr):
    report = BatchReport()  # stderr is no terminal: no bar
    report(0, 2, [])
    report(1, 2, ROWS)
    report(2, 2, ROWS[:1])
    report.close()
    assert stderr.getvalue() == ("vids fleet: error: vehicle b: broken\n"
                                 "batch 1/2 done (2 vehicles so far)\nbatch 2/2 done (3 vehicles so far)\n")


def test_fleet_report_with_a_bar_keeps_the_error_lines(stderr):
    report = BatchReport(enabled=True)
    report(0, 2, [])
    report(1, 2, ROWS)
    report.close()
    assert "vids fleet: error: vehicle b: broken\n" in stderr.getvalue()
    assert "batch 1/2 done" not in stderr.getvalue() and report.vehicles == 2


def test_ingest_reads_the_same_with_a_bar_over_small_chunks(monkeypatch, stderr, tmp_path):
    plain = ingest_log(I3, "bmw-i3", progress=True)
    assert stderr.getvalue() == ""
    monkeypatch.setattr(readers, "BAR_ROWS", 7)
    monkeypatch.setattr(readers, "bar_enabled", lambda progress: True)
    barred = ingest_log(I3, "bmw-i3", progress=True)
    pd.testing.assert_frame_equal(plain.trace, barred.trace, check_exact=True)
    assert plain.report == barred.report and "reading" in stderr.getvalue()


def test_ingest_row_numbers_survive_the_chunks(monkeypatch, tmp_path):
    monkeypatch.setattr(readers, "BAR_ROWS", 2)
    path = tmp_path / "log.csv"
    path.write_text("t,v\n0,1\n\n0.05,2\n0.1,3,9\n")
    with pytest.raises(InputError, match="row 4"):
        readers.read_log(path, [("v", "speed")], time="t", progress=True)


def test_cli_ingest_output_is_unchanged_off_a_terminal(tmp_path, capsys):
    assert main(["ingest", str(I3), "--mapping", "bmw-i3", "-o", str(tmp_path / "o.csv")]) == 0
    out = capsys.readouterr()
    assert out.out == "" and out.err.count("\n") == 1 and out.err.endswith(f"wrote {tmp_path / 'o.csv'}\n")


def test_training_traces_load_the_same_with_a_bar(monkeypatch, stderr, tmp_path):
    drives = [simulate("urban", duration=5, seed=s) for s in (1, 2)]
    path = tmp_path / "d.csv"
    drives[1].to_csv(path, index=False)
    quiet = _load([drives[0], path], progress=True)
    assert stderr.getvalue() == ""
    monkeypatch.setattr("vids.progress.bar_enabled", lambda progress: True)
    loud = _load(iter([drives[0], path]), progress=True)  # any iterable
    assert [n for n, _ in quiet] == [n for n, _ in loud] == ["trace 0", str(path)]
    for (_, a), (_, b) in zip(quiet, loud):
        pd.testing.assert_frame_equal(a, b)
    assert "reading traces" in stderr.getvalue()
