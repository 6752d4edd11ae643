"""Robustness of the command line: bad input files give one located line, exit 2, no output.

Every corruption is made from a real trace and fed to ``vids detect`` / ``train`` /
``evaluate``.  The contract (docs/design.md, "CLI"): exit status 2, exactly one line on
stderr naming the file (and the column and row where they exist), no traceback,
and no output file left behind (nor a temporary one).

Each case runs in-process through :func:`vids.cli.main` (fast, so hypothesis can
generate many) and a representative subset also as a real ``python -m vids``
subprocess, where a traceback or a wrong exit status cannot hide.
"""

from __future__ import annotations

import os
import stat
import subprocess
import sys
import textwrap

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from _plant import drive, trained_model
from vids.cli import main
from vids.trace import write_trace

pytestmark = pytest.mark.filterwarnings("ignore::hypothesis.errors.HypothesisWarning")  # big reprs of traces
FAST = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A saved model and a clean 20 Hz test trace (CSV text)."""
    d = tmp_path_factory.mktemp("robust_cli")
    model = d / "m.vids"
    trained_model().save(model)
    clean = drive(20.0, seed=77)
    path = d / "clean.csv"
    write_trace(clean, path)
    return d, str(model), path.read_text()


def _set(text: str, row: int, column: str, value: str) -> str:
    """``text`` (CSV) with the cell at 1-based data ``row`` and ``column`` replaced."""
    lines = text.splitlines()
    j = lines[0].split(",").index(column)
    cells = lines[row].split(",")
    cells[j] = value
    lines[row] = ",".join(cells)
    return "\n".join(lines) + "\n"


def _cell(text: str, row: int, column: str) -> str:
    lines = text.splitlines()
    return lines[row].split(",")[lines[0].split(",").index(column)]


def _drop_column(text: str, column: str, rename: str | None = None) -> str:
    rows = [ln.split(",") for ln in text.splitlines()]
    j = rows[0].index(column)
    if rename is not None:
        rows[0][j] = rename
    else:
        rows = [r[:j] + r[j + 1:] for r in rows]
    return "\n".join(",".join(r) for r in rows) + "\n"


def _dup_column(text: str, column: str) -> str:
    rows = [ln.split(",") for ln in text.splitlines()]
    j = rows[0].index(column)
    return "\n".join(",".join(r + [r[j]]) for r in rows) + "\n"


#: name -> (make bad CSV bytes from clean text, column, row, words in the message)
CSV_CASES = {
    "text-in-number": (lambda s: _set(s, 7, "speed", "fast"), "speed", 7, "not a number"),
    "comma-decimal": (lambda s: _set(s, 8, "accel", '"0,5"'), "accel", 8, "not a number"),
    "nan-command": (lambda s: _set(s, 3, "throttle", "NaN"), "throttle", 3, "missing value"),
    "empty-t": (lambda s: _set(s, 4, "t", ""), "t", 4, "missing value"),
    "inf-reading": (lambda s: _set(s, 9, "accel", "-inf"), "accel", 9, "not finite"),
    "overflow-reading": (lambda s: _set(s, 9, "yaw_rate", "1e999"), "yaw_rate", 9, "not finite"),
    "throttle>1": (lambda s: _set(s, 4, "throttle", "1.5"), "throttle", 4, "above 1"),
    "brake<0": (lambda s: _set(s, 5, "brake", "-0.01"), "brake", 5, "below 0"),
    "steer<-1": (lambda s: _set(s, 6, "steer", "-1.2"), "steer", 6, "below -1"),
    "negative-speed": (lambda s: _set(s, 10, "speed", "-0.3"), "speed", 10, "below 0"),
    "duplicated-t": (lambda s: _set(s, 6, "t", _cell(s, 5, "t")), "t", 6, "duplicated time"),
    "t-backwards": (lambda s: _set(s, 6, "t", "0.1"), "t", 6, "backwards"),
    "irregular-rate": (lambda s: _set(s, 6, "t", repr(float(_cell(s, 5, "t")) + 0.001)), "t", 6, "irregular"),
    "missing-column": (lambda s: _drop_column(s, "speed"), "speed", None, "missing required column"),
    "channel-the-model-needs": (lambda s: _drop_column(s, "yaw_rate"), "yaw_rate", None, "the model was trained with"),
    "misnamed-column": (lambda s: _drop_column(s, "speed", rename="Speed"), "speed", None, "misnamed"),
    "duplicated-column": (lambda s: _dup_column(s, "accel"), "accel", None, "duplicated column"),
    "truncated-line": (lambda s: s[: s.index("\n", 500) + 12], None, "truncated", "fields where the header"),
    "header-only": (lambda s: s.splitlines()[0] + "\n", None, None, "no samples"),
    "quoted-line-break": (lambda s: _set(s, 3, "true_speed", '"1\n2"'), None, 3, "fields where the header"),
    "empty": (lambda s: "", None, None, "empty file"),
    "binary": (lambda s: b"\x89PNG\r\n\x1a\n\x00\x00" + bytes(range(256)), None, None, "binary"),
    "latin-1": (lambda s: s[:300].encode() + "d\xe9j\xe0".encode("latin-1"), None, None, "not UTF-8"),
}


def _with_attack_column(text: str, bad_row: int) -> str:
    lines = text.splitlines()
    out = [lines[0] + ",attack"] + [ln + (",0.5" if i == bad_row else ",0") for i, ln in enumerate(lines) if i > 0]
    return "\n".join(out) + "\n"


CSV_CASES["attack-label-0.5"] = (lambda s: _with_attack_column(s, 12), "attack", 12, "not 0 or 1")


def _write(d, name, content) -> str:
    p = d / name
    p.write_bytes(content if isinstance(content, bytes) else content.encode())
    return str(p)


def _check_one_line(err: str, path: str, column, row, words) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    line = lines[0]
    assert "Traceback" not in err
    assert path in line
    if column is not None:
        assert f"column {column!r}" in line
    if isinstance(row, int):
        assert f"row {row}:" in line
    elif row == "truncated":
        assert "row " in line
    if words:
        assert words in line
    return line


def _no_output(out_dir, name):
    assert not (out_dir / name).exists()
    assert not [p for p in os.listdir(out_dir) if p.endswith(".tmp")]


@pytest.mark.parametrize("case", sorted(CSV_CASES))
def test_detect_rejects_bad_csv_in_process(files, tmp_path, capsys, case):
    d, model, clean = files
    make, column, row, words = CSV_CASES[case]
    bad = _write(tmp_path, "bad.csv", make(clean))
    assert main(["detect", "--model", model, bad, "-o", str(tmp_path / "v.csv")]) == 2
    captured = capsys.readouterr()
    _check_one_line(captured.err, bad, column, row, words)
    assert captured.out == ""
    _no_output(tmp_path, "v.csv")


def _run(*args, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "vids", *args], capture_output=True, text=True, cwd=cwd)


@pytest.mark.parametrize("case", ["text-in-number", "binary"])  # every case runs in process above
def test_detect_rejects_bad_csv_as_a_process(files, tmp_path, case):
    d, model, clean = files
    make, column, row, words = CSV_CASES[case]
    bad = _write(tmp_path, "bad.csv", make(clean))
    proc = _run("detect", "--model", model, bad, "-o", str(tmp_path / "v.csv"))
    assert proc.returncode == 2, proc.stderr
    _check_one_line(proc.stderr, bad, column, row, words)
    _no_output(tmp_path, "v.csv")


def test_train_and_evaluate_reject_bad_traces_and_leave_nothing(files, tmp_path):
    d, model, clean = files
    bad = _write(tmp_path, "bad.csv", _set(clean, 15, "brake", "lots"))
    proc = _run("train", bad, "-o", str(tmp_path / "new.vids"), "--epochs", "2")
    assert proc.returncode == 2
    _check_one_line(proc.stderr, bad, "brake", 15, "not a number")
    _no_output(tmp_path, "new.vids")
    proc = _run("evaluate", "--model", model, bad, "-o", str(tmp_path / "r.json"))
    assert proc.returncode == 2
    assert "brake" in proc.stderr.splitlines()[-1] and "Traceback" not in proc.stderr
    _no_output(tmp_path, "r.json")


def test_parquet_with_wrong_types_or_garbage(files, tmp_path, capsys):
    d, model, clean = files
    tr = pd.read_csv(pd.io.common.StringIO(clean))
    cases = {
        "strings.parquet": (tr.astype({"accel": str}), "accel"),
        "datetime.parquet": (tr.assign(t=pd.to_datetime(tr["t"], unit="s")), "t"),
        "bytes.parquet": (tr.assign(speed=tr["speed"].astype(str).str.encode("ascii")), "speed"),
        "lists.parquet": (tr.assign(yaw_rate=[[v] for v in tr["yaw_rate"]]), "yaw_rate"),
    }
    for name, (df, column) in cases.items():
        p = tmp_path / name
        df.to_parquet(p)
        assert main(["detect", "--model", model, str(p), "-o", str(tmp_path / "v.csv")]) == 2
        _check_one_line(capsys.readouterr().err, str(p), column, None, "expected a number")
    junk = tmp_path / "junk.parquet"
    junk.write_bytes(b"PAR1" + bytes(100) + b"PAR1")
    assert main(["detect", "--model", model, str(junk), "-o", str(tmp_path / "v.csv")]) == 2
    _check_one_line(capsys.readouterr().err, str(junk), None, None, "Parquet")
    _no_output(tmp_path, "v.csv")


def test_trace_at_another_rate_is_refused_by_detect_and_evaluate(files, tmp_path, capsys):
    d, model, _ = files
    slow = tmp_path / "slow.csv"
    write_trace(drive(20.0, seed=5, dt=0.1), slow)
    millis = tmp_path / "millis.csv"  # t logged in milliseconds by mistake
    write_trace(drive(20.0, seed=5).assign(t=lambda df: df["t"] * 1000), millis)
    for path in (slow, millis):
        for cmd in (["detect", "--model", model, str(path), "-o", str(tmp_path / "v.csv")],
                    ["evaluate", "--model", model, str(path), "-o", str(tmp_path / "r.json")]):
            assert main(cmd) == 2
            err = capsys.readouterr().err.strip().splitlines()
            assert str(path) in err[-1] and "column 't'" in err[-1] and "trained at 20 Hz" in err[-1], err
    _no_output(tmp_path, "v.csv")
    _no_output(tmp_path, "r.json")


def test_bad_model_files_through_the_cli(files, tmp_path, capsys):
    d, model, clean = files
    trace = _write(tmp_path, "ok.csv", clean)
    blob = open(model, "rb").read()
    bad = {
        "truncated.vids": blob[: len(blob) // 3],
        "garbage.vids": os.urandom(2000),
        "empty.vids": b"",
        "trace-as-model.vids": clean.encode(),
    }
    for name, content in bad.items():
        p = _write(tmp_path, name, content)
        assert main(["detect", "--model", p, trace, "-o", str(tmp_path / "v.csv")]) == 2, name
        _check_one_line(capsys.readouterr().err, p, None, None, None)
    proc = _run("detect", "--model", p, trace, "-o", str(tmp_path / "v.csv"))  # and one as a process
    assert proc.returncode == 2, proc.stderr
    _check_one_line(proc.stderr, p, None, None, None)
    _no_output(tmp_path, "v.csv")


def test_unwritable_outputs_are_one_line_errors(files, tmp_path, capsys):
    d, model, clean = files
    trace = _write(tmp_path, "ok.csv", clean)
    a_file = tmp_path / "plain"
    a_file.write_text("x")
    a_dir = tmp_path / "adir"
    a_dir.mkdir()
    for out in (str(a_dir), str(a_file / "v.csv"), str(tmp_path / "v.json")):
        assert main(["detect", "--model", model, trace, "-o", out]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert out in err[-1] and err[-1].startswith("vids detect: error:"), err
    assert main(["train", trace, "-o", str(a_dir), "--epochs", "2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert str(a_dir) in err[-1] and "directory" in err[-1]
    assert sorted(os.listdir(a_dir)) == [] and a_file.read_text() == "x"
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]


def test_written_files_get_ordinary_permissions(files, tmp_path):
    d, model, clean = files
    trace = _write(tmp_path, "ok.csv", clean)
    code = textwrap.dedent(f"""
        import os, sys
        os.umask(0o022)
        from vids.cli import main
        sys.exit(main(["detect", "--model", {model!r}, {trace!r}, "-o", {str(tmp_path / "v.csv")!r}]))
    """)
    assert subprocess.run([sys.executable, "-c", code], capture_output=True).returncode == 0
    assert stat.S_IMODE(os.stat(tmp_path / "v.csv").st_mode) == 0o644  # as open(..., "w") would make it


# -- hypothesis: the CLI path over generated traces --------------------------------------------------------

@st.composite
def valid_traces(draw, n_min=3, n_max=80):
    n = draw(st.integers(n_min, n_max))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    t0 = draw(st.sampled_from([0.0, 12.345, 1.7e9]))  # from zero, odd, a Unix time stamp
    t = t0 + np.arange(n) * 0.05 + rng.uniform(-2e-4, 2e-4, n)  # a ms-resolution logger; see docs/robustness.md
    df = pd.DataFrame({
        "t": t, "throttle": rng.uniform(0, 1, n), "brake": rng.uniform(0, 1, n) * (rng.random(n) < 0.2),
        "steer": rng.uniform(-1, 1, n), "speed": rng.uniform(0, 45, n), "yaw_rate": rng.normal(0, 0.2, n),
        "accel": rng.normal(0, 2, n),
    })
    if draw(st.booleans()):
        df["attack"] = (rng.random(n) < 0.3).astype(int)
    if draw(st.booleans()):
        df.insert(3, "vehicle_id", "car-7")
    return df


#: kind -> value written into the cell (None: this kind is a valid value for that column)
CORRUPT = {
    "text": lambda col: "n/a",
    "inf": lambda col: "inf",
    "range": lambda col: {"throttle": "1.0001", "brake": "-1", "steer": "1.5", "speed": "-2", "attack": "3"}.get(col),
    "empty": lambda col: "" if col in ("t", "throttle", "brake", "steer", "attack") else None,
}


@FAST
@given(valid_traces(), st.sampled_from(["t", "throttle", "brake", "steer", "speed", "yaw_rate", "accel", "attack"]),
       st.sampled_from(sorted(CORRUPT)), st.data())
def test_cli_locates_any_single_corruption(files, tmp_path_factory, df, column, kind, data):
    d, model, _ = files
    value = CORRUPT[kind](column)
    if value is None or column not in df.columns:
        return  # a valid value for this column (an empty reading is a missing reading)
    row = data.draw(st.integers(1, len(df)))
    out = tmp_path_factory.mktemp("hc")
    text = _set(df.to_csv(index=False), row, column, value)
    bad = _write(out, "bad.csv", text)
    err_file = out / "err.txt"
    with open(err_file, "w") as fh:
        old, sys.stderr = sys.stderr, fh
        try:
            rc = main(["detect", "--model", model, bad, "-o", str(out / "v.csv")])
        finally:
            sys.stderr = old
    assert rc == 2
    _check_one_line(err_file.read_text(), bad, column, row, None)
    _no_output(out, "v.csv")


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(valid_traces(n_min=2))
def test_cli_accepts_any_valid_trace(files, tmp_path_factory, df):
    d, model, _ = files
    out = tmp_path_factory.mktemp("hv")
    path = _write(out, "ok.csv", df.to_csv(index=False))
    with open(out / "o.txt", "w") as fh:
        old, sys.stdout = sys.stdout, fh
        try:
            rc = main(["detect", "--model", model, path, "-o", str(out / "v.csv")])
        finally:
            sys.stdout = old
    assert rc == 0
    v = pd.read_csv(out / "v.csv")
    assert len(v) == len(df) and np.array_equal(v["t"].to_numpy(), df["t"].to_numpy())
    assert np.isfinite(v[["s1", "s2"]].to_numpy()).all()
    assert set(v["alarm"].unique()) <= {0, 1}


# -- killed during a write -------------------------------------------------------------------------------------

KILL = textwrap.dedent("""
    import os, signal, sys, zipfile
    import pandas as pd
    what, model, target, trace, kill = sys.argv[1:]
    if what == "model":
        orig = zipfile.ZipFile.writestr
        def writestr(self, name, data, *a, **k):
            orig(self, name, data, *a, **k)
            if name == "header.json":                  # the header is on disk, the arrays are not ...
                self.fp.flush()
                os.kill(os.getpid(), signal.SIGKILL)   # ... and the process dies
        if kill == "kill":
            zipfile.ZipFile.writestr = writestr
        import vids
        vids.load_model(model).save(target)
    else:
        orig = pd.DataFrame.to_csv
        def to_csv(self, path, **kw):
            orig(self.iloc[: len(self) // 2], path, **kw)
            os.kill(os.getpid(), signal.SIGKILL)
        if kill == "kill":
            pd.DataFrame.to_csv = to_csv
        from vids.cli import main
        sys.exit(main(["detect", "--model", model, trace, "-o", target]))
""")


@pytest.mark.parametrize("what", ["model", "verdicts"])
def test_no_half_written_file_when_killed(files, tmp_path, what):
    d, model, clean = files
    trace = _write(tmp_path, "ok.csv", clean)
    target = tmp_path / ("out.vids" if what == "model" else "v.csv")
    target.write_bytes(b"previous content")
    proc = subprocess.run([sys.executable, "-c", KILL, what, model, str(target), trace, "kill"], capture_output=True)
    assert proc.returncode == -9, proc.stderr  # really killed mid-write
    assert target.read_bytes() == b"previous content"  # the old file is untouched, never half-replaced
    assert len([p for p in os.listdir(tmp_path) if p.endswith(".tmp")]) == 1  # only the dead writer's temporary
    proc = subprocess.run([sys.executable, "-c", KILL, what, model, str(target), trace, "live"], capture_output=True)
    assert proc.returncode == 0, proc.stderr  # the same write, not killed, replaces the file completely
    if what == "model":
        import vids

        assert vids.load_model(target).threshold() == vids.load_model(model).threshold()
    else:
        assert len(pd.read_csv(target)) == len(pd.read_csv(trace))
