"""One self-contained HTML page per drive, for an analyst (``vids report``).

The page shows, on one shared, zoomable time axis: the commands (``throttle``,
``brake``, ``steer`` when present); each reading (``speed``, ``yaw_rate``,
``accel``) with what the model expected (the reading less its innovation, so
``r = reading - expected``); the residuals; each test's statistic against its
threshold (window test ``|s1|`` against ``t1`` and ``s2`` against ``t2 = gamma t1``,
Page test ``page`` against ``h``, command-response test ``response`` against its
``h``, the last two when the verdicts have them); a row of events (attack truth,
alarm, the test that alarmed, the ``suspect`` channel); alarms and attack truth
shaded across every row; and a table of incidents (click one to zoom to it).

Why plotly: it writes a complete page with its JavaScript inlined
(``include_plotlyjs=True``), so the file opens offline and nothing is fetched;
shared-x subplots give linked zoom and pan across all rows for free; numpy arrays
are embedded as base64 typed arrays, not decimal text; and it is a plain PyPI
dependency with no JavaScript to vendor or build.  Bokeh inlines a similar
amount of JavaScript, and matplotlib (already a dependency, for the paper's
figures) gives no interactive zoom in a static page.  The price is the size of
plotly.js (about 4.8 MB, the bulk of every page).

Display decimation keeps the page small however long the drive: each signal
keeps the minimum and maximum of each of :data:`BUCKETS` buckets (so a
one-sample spike survives) plus every sample within :data:`FULL_PAD_S` of an
alarm or attack (full rate where the analyst zooms in, up to
:data:`FULL_MAX` samples), and is stored as float32.  Page weight, measured:
a 1 h drive at 20 Hz (72,000 samples, simulated urban with two attacks, 9
incidents) is 5.9 MB, of which 4.8 MB is plotly.js and 1.1 MB data; with a
threshold low enough for about 180 incidents, 6.8 MB (the full-rate samples around
alarms, capped by :data:`FULL_MAX`); a 60 s drive, 5.0 MB.  The data part no
longer grows with the drive's length.
Shading and incidents work on the full-rate verdicts; shaded spans closer than
one bucket are merged for display only.
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

#: display buckets per signal (each keeps its minimum and maximum)
BUCKETS = 2000
#: seconds around each alarm and attack span kept at full rate
FULL_PAD_S = 5.0
#: at most this many samples kept at full rate around alarms and attacks
FULL_MAX = 8_000
#: alarm runs closer than this (seconds) form one incident
INCIDENT_GAP_S = 1.0
#: incidents listed in the table (the rest are counted)
MAX_INCIDENTS = 500

COLORS = {"alarm": "rgba(214,39,40,0.25)", "attack": "rgba(255,160,0,0.18)"}
PALETTE = ("#1f77b4", "#2ca02c", "#8c564b", "#e377c2", "#17becf", "#7f7f7f", "#bcbd22")


@dataclass(frozen=True)
class Thresholds:
    """The thresholds the verdicts were made with: window test ``t1``, ``t2``; Page ``h``; response ``h``."""

    t1: float
    t2: float
    page: float = math.inf
    response: float = math.inf

    @classmethod
    def of(cls, model, method: str = "ukf-mlp") -> "Thresholds":
        """The calibrated thresholds of ``model`` for ``method``."""
        t1 = model.threshold(method)
        response = model.response_threshold if model.response_runner(method) is not None else math.inf
        return cls(t1, model.gamma(method) * t1, model.page_threshold(method), float(response))


@dataclass(frozen=True)
class Incident:
    """A run of alarms (runs closer than :data:`INCIDENT_GAP_S` merged): times in trace seconds."""

    start: float
    end: float
    duration: float
    channels: str
    tests: str
    peak: str
    attack: str


def runs(flag) -> np.ndarray:
    """``(k, 2)`` half-open index spans ``[start, stop)`` where ``flag`` is non-zero.

    >>> runs([0, 1, 1, 0, 1]).tolist()
    [[1, 3], [4, 5]]
    """
    f = np.asarray(flag) != 0
    d = np.diff(np.concatenate([[0], f.astype(np.int8), [0]]))
    return np.column_stack([np.flatnonzero(d == 1), np.flatnonzero(d == -1)])


def merge_runs(spans: np.ndarray, t: np.ndarray, gap_s: float) -> np.ndarray:
    """Join spans whose gap (from the last sample of one to the first of the next) is <= ``gap_s``.

    >>> merge_runs(runs([1, 0, 1, 0, 0, 0, 1]), np.arange(7.0), 2.0).tolist()
    [[0, 3], [6, 7]]
    """
    out: list[list[int]] = []
    for a, b in spans.tolist():
        if out and t[a] - t[out[-1][1] - 1] <= gap_s:
            out[-1][1] = b
        else:
            out.append([a, b])
    return np.array(out, dtype=int).reshape(-1, 2)


def display_indices(y: np.ndarray, buckets: int = BUCKETS, keep: np.ndarray | None = None) -> np.ndarray:
    """Sorted sample indices to draw ``y``: each bucket's min and max (and first NaN, so gaps stay), plus ``keep``.

    >>> display_indices(np.array([0.0, 5.0, 1.0, 2.0, -3.0, 1.0]), buckets=2).tolist()
    [0, 1, 3, 4]
    """
    n = len(y)
    if n <= 2 * buckets:
        return np.arange(n)
    size = -(-n // buckets)
    rows = -(-n // size)
    pad = np.full(rows * size, np.nan)
    pad[:n] = y
    pad = pad.reshape(rows, size)
    nan = np.isnan(pad)
    base = np.arange(rows) * size
    picks = [base + np.argmin(np.where(nan, np.inf, pad), axis=1),
             base + np.argmax(np.where(nan, -np.inf, pad), axis=1)]
    gaps = nan[:, :].copy()
    gaps[-1, n - base[-1]:] = False  # the padding is not a gap
    has_gap = gaps.any(axis=1)
    picks.append((base + np.argmax(gaps, axis=1))[has_gap])
    if keep is not None:
        picks.append(np.flatnonzero(keep))
    idx = np.unique(np.concatenate(picks))
    return idx[idx < n]


def alarms_by_test(verdicts: pd.DataFrame, th: Thresholds) -> dict[str, np.ndarray]:
    """Which test alarmed on each sample: ``window`` (recomputed from ``s1``, ``s2``), then every test with a
    ``<test>_alarm`` column of the verdicts (docs/design.md, "Verdicts"), in column order.

    >>> v = pd.DataFrame({"alarm": [1, 1, 0], "s1": [9.0, 0.0, 0.0], "s2": [1.0, 0.0, 0.0],
    ...                   "stuck_alarm": [0, 1, 0]})
    >>> {k: a.tolist() for k, a in alarms_by_test(v, Thresholds(1.0, 0.0)).items()}
    {'window': [True, False, False], 'stuck': [False, True, False]}
    """
    alarm = verdicts["alarm"].to_numpy() != 0
    out = {}
    others = np.zeros(len(verdicts), bool)
    for col in verdicts.columns:
        if str(col).endswith("_alarm"):
            hit = out[str(col)[:-len("_alarm")]] = verdicts[col].to_numpy() != 0
            others |= hit
    s1, s2 = verdicts["s1"].to_numpy(), verdicts["s2"].to_numpy()
    with np.errstate(invalid="ignore"):
        own = (np.abs(s1) > th.t1) & (s2 > th.t2)
    return {"window": alarm & (own | ~others), **out}


def incidents(verdicts: pd.DataFrame, th: Thresholds, gap_s: float = INCIDENT_GAP_S) -> list[Incident]:
    """The alarm runs of ``verdicts`` (closer than ``gap_s`` joined) with channels, tests and peaks.

    ``channels`` are the ``suspect`` values inside the run when the verdicts have
    that column, else the tests that alarmed; ``peak`` is each alarming test's
    largest statistic in the run with its threshold; ``attack`` says whether the
    run overlaps attack truth (empty without an ``attack`` column).
    """
    t = verdicts["t"].to_numpy(dtype=float)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    by_test = alarms_by_test(verdicts, th)
    stats = {"window": ("|s1|", np.abs(verdicts["s1"].to_numpy()), th.t1, "t1"),
             "page": ("page", verdicts.get("page"), th.page, "h"),
             "response": ("response", verdicts.get("response"), th.response, "h")}
    suspect = verdicts["suspect"].fillna("").astype(str).to_numpy() if "suspect" in verdicts.columns else None
    attack = verdicts["attack"].to_numpy() != 0 if "attack" in verdicts.columns else None
    out = []
    for a, b in merge_runs(runs(verdicts["alarm"].to_numpy()), t, gap_s).tolist():
        tests = [name for name in by_test if by_test[name][a:b].any()]
        peaks = []
        for name in tests:
            if name not in stats:  # a test without a statistic column (kinematic, stuck)
                continue
            label, values, h, hname = stats[name]
            peaks.append(f"{label} {np.nanmax(np.asarray(values, float)[a:b]):.4g} ({hname} {h:.4g})")
        names = "+".join(tests)
        if suspect is not None:
            seen = dict.fromkeys(s for s in suspect[a:b] if s)
            names = ", ".join(seen) or names
        truth = "" if attack is None else ("yes" if attack[a:b].any() else "no")
        out.append(Incident(float(t[a]), float(t[b - 1]), float(t[b - 1] - t[a] + dt), names,
                            "+".join(tests), "; ".join(peaks), truth))
    return out


def _time_dtype(t: np.ndarray):
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    return np.float32 if np.nanmax(np.abs(t), initial=0.0) * 2.0 ** -23 < dt / 100 else np.float64


def figure(trace: pd.DataFrame, verdicts: pd.DataFrame, th: Thresholds, buckets: int = BUCKETS):
    """The plotly figure: signals, expectations, residuals, statistics, events, shading."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    t = verdicts["t"].to_numpy(dtype=float)
    n = len(t)
    dt = float(np.median(np.diff(t))) if n > 1 else 0.05
    tdt = _time_dtype(t)
    alarm = verdicts["alarm"].to_numpy() != 0
    attack = trace["attack"].to_numpy() != 0 if "attack" in trace.columns else None
    keep = np.zeros(n, bool)
    pad = int(round(FULL_PAD_S / dt)) if dt > 0 else 0
    for flag in (alarm, attack):
        if flag is None:
            continue
        for a, b in runs(flag).tolist():
            if keep.sum() >= FULL_MAX:
                break
            keep[max(a - pad, 0):min(b + pad, n)] = True

    def col(frame, name):
        return frame[name].to_numpy(dtype=float) if name in frame.columns else None

    rows: list[tuple[str, list]] = []  # (y-axis title, [(name, values, style)])
    rows.append(("command", [(c, col(trace, c), {}) for c in ("throttle", "brake", "steer") if c in trace.columns]))
    for c, unit in (("speed", "m/s"), ("yaw_rate", "rad/s"), ("accel", "m/s²")):
        reading, r = col(trace, c), col(verdicts, f"r_{c}")
        if reading is None or not np.isfinite(reading).any():
            continue
        series = [(c, reading, {})]
        if r is not None and np.isfinite(r).any():
            series.append((f"{c} expected", reading - r, {"dash": "dot"}))
        rows.append((f"{c} [{unit}]", series))
    rows.append(("residual", [(c, col(verdicts, c), {}) for c in ("r_speed", "r_yaw_rate", "r_accel", "r_response")
                              if c in verdicts.columns and np.isfinite(col(verdicts, c)).any()]))
    window = [("|s1|", np.abs(col(verdicts, "s1")), {}), ("s2", col(verdicts, "s2"), {})]
    rows.append(("window test", window + [("t1", th.t1, {"dash": "dash"}), ("t2", th.t2, {"dash": "dot"})]))
    if "page" in verdicts.columns:
        rows.append(("Page test", [("page", col(verdicts, "page"), {}), ("page h", th.page, {"dash": "dash"})]))
    if "response" in verdicts.columns:
        rows.append(("response test", [("response", col(verdicts, "response"), {}),
                                       ("response h", th.response, {"dash": "dash"})]))
    # the events row: one line per kind, a bar where it is on
    events = {}
    if attack is not None:
        events["attack (truth)"] = attack
    events["alarm"] = alarm
    events.update({f"{k} test": v for k, v in alarms_by_test(verdicts, th).items() if v.any()})
    if "suspect" in verdicts.columns:
        s = verdicts["suspect"].fillna("").astype(str).to_numpy()
        for name in dict.fromkeys(v for v in s if v):
            events[f"suspect: {name}"] = s == name
    heights = [1.0] * len(rows) + [0.25 + 0.1 * len(events)]
    fig = make_subplots(rows=len(rows) + 1, cols=1, shared_xaxes=True, vertical_spacing=0.012, row_heights=heights)
    for i, (title, series) in enumerate(rows, start=1):
        for name, values, style in series:
            if np.isscalar(values):  # a threshold: a flat line over the drive
                if not math.isfinite(values):
                    continue
                x, y = np.array([t[0], t[-1]], tdt), np.array([values, values], np.float32)
                line = {"color": "black", "width": 1, **style}
            else:
                idx = display_indices(values, buckets, keep)
                x, y, line = t[idx].astype(tdt), values[idx].astype(np.float32), {"width": 1.2, **style}
            fig.add_trace(go.Scatter(x=x, y=y, name=name, mode="lines", line=line, legendgroup=title,
                                     legendgrouptitle_text=title, hovertemplate="%{y:.4g}"), row=i, col=1)
        fig.update_yaxes(title_text=title, title_font_size=11, row=i, col=1)
    er = len(rows) + 1
    for k, (name, flag) in enumerate(events.items()):
        xs, ys = [], []
        for a, b in runs(flag).tolist():
            xs += [t[a], t[b - 1] + dt, None]
            ys += [name, name, None]
        color = ("orange" if name.startswith("attack") else "crimson" if name == "alarm"
                 else "#9467bd" if name.endswith(" test") else PALETTE[k % len(PALETTE)])
        # a tick at each end keeps a one-sample run visible at any zoom; the bar has its true length
        fig.add_trace(go.Scatter(x=xs or [t[0]], y=ys or [name], name=name, mode="lines+markers", showlegend=False,
                                 line={"width": 7, "color": color}, marker={"symbol": "line-ns", "size": 11,
                                                                            "line": {"width": 1.5, "color": color}},
                                 hovertemplate=f"{name}<extra></extra>"), row=er, col=1)
    fig.update_yaxes(type="category", categoryorder="array", categoryarray=list(events)[::-1], tickfont_size=10,
                     row=er, col=1)
    fig.update_xaxes(title_text="t [s]", row=er, col=1)
    # shading across every row: attack truth below, alarms above; spans closer than a bucket merged
    merge = (t[-1] - t[0]) / buckets if n > 1 else 0.0
    for kind, flag in (("attack", attack), ("alarm", alarm)):
        if flag is None:
            continue
        for j, (a, b) in enumerate(merge_runs(runs(flag), t, merge).tolist()):
            fig.add_shape(type="rect", xref="x", yref="paper", x0=t[a], x1=t[b - 1] + dt, y0=0, y1=1,
                          fillcolor=COLORS[kind], line_width=0, layer="below", legendgroup=f"shade-{kind}",
                          name="attack (truth)" if kind == "attack" else "alarm", showlegend=j == 0)
    fig.update_layout(height=170 * len(rows) + 160, template="plotly_white", hovermode="x unified",
                      margin={"l": 70, "r": 20, "t": 30, "b": 40}, legend={"groupclick": "toggleitem"})
    return fig


PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 1em 2em; color: #222; }}
h1 {{ font-size: 1.3em; }} h2 {{ font-size: 1.1em; margin-top: 1.5em; }}
table {{ border-collapse: collapse; font-size: 0.9em; }}
td, th {{ border: 1px solid #ccc; padding: 0.2em 0.6em; text-align: left; }}
table.meta th {{ background: #f4f4f4; }} table.incidents tbody tr {{ cursor: pointer; }}
table.incidents tbody tr:hover {{ background: #fde8e8; }} .num {{ text-align: right; }}
</style></head><body>
<h1>{title}</h1>
<table class="meta">{meta}</table>
<h2>Signals, residuals and tests</h2>
<p>Red: alarm. Orange: attack (ground truth in the trace). Drag to zoom, double-click to reset;
click a legend entry to hide it.</p>
{plot}
<h2>Incidents ({count})</h2>
{incidents}
<script>
document.querySelectorAll("table.incidents tbody tr").forEach(function (row) {{
  row.addEventListener("click", function () {{
    var a = parseFloat(row.dataset.start), b = parseFloat(row.dataset.end), pad = Math.max(5, (b - a) * 0.5);
    Plotly.relayout("vids-report-plot", {{"xaxis.range": [a - pad, b + pad]}});
    document.getElementById("vids-report-plot").scrollIntoView();
  }});
}});
</script>
</body></html>
"""


def incident_table(items: list[Incident], limit: int = MAX_INCIDENTS) -> str:
    """The incidents as an HTML table (the first ``limit``, the rest counted)."""
    if not items:
        return "<p>No alarms.</p>"
    truth = any(i.attack for i in items)
    head = ["#", "start [s]", "end [s]", "duration [s]", "channel(s)", "test(s)", "peak statistic"]
    head += ["attack"] if truth else []
    lines = ['<table class="incidents"><thead><tr>' + "".join(f"<th>{h}</th>" for h in head) + "</tr></thead><tbody>"]
    for k, i in enumerate(items[:limit], start=1):
        cells = [f'<td class="num">{k}</td>', f'<td class="num">{i.start:.2f}</td>',
                 f'<td class="num">{i.end:.2f}</td>', f'<td class="num">{i.duration:.2f}</td>',
                 f"<td>{html.escape(i.channels)}</td>",
                 f"<td>{html.escape(i.tests)}</td>", f"<td>{html.escape(i.peak)}</td>"]
        cells += [f"<td>{i.attack}</td>"] if truth else []
        lines.append(f'<tr data-start="{i.start!r}" data-end="{i.end!r}">' + "".join(cells) + "</tr>")
    lines.append("</tbody></table>")
    if len(items) > limit:
        lines.append(f"<p>... and {len(items) - limit} more (the first {limit} are listed).</p>")
    return "\n".join(lines)


def render(trace: pd.DataFrame, verdicts: pd.DataFrame, th: Thresholds, title: str = "vids report",
           meta: dict[str, str] | None = None) -> str:
    """The whole page as a string: plotly.js inlined, no network fetch."""
    fig = figure(trace, verdicts, th)
    plot = fig.to_html(full_html=False, include_plotlyjs=True, div_id="vids-report-plot",
                       config={"displaylogo": False, "responsive": True, "scrollZoom": False})
    items = incidents(verdicts, th)
    rows = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(str(v))}</td></tr>" for k, v in (meta or {}).items())
    return PAGE.format(title=html.escape(title), meta=rows, plot=plot, count=len(items),
                       incidents=incident_table(items))


def write_report(path, trace: pd.DataFrame, verdicts: pd.DataFrame, th: Thresholds, title: str = "vids report",
                 meta: dict[str, str] | None = None) -> int:
    """Render and write the page atomically; return its size in bytes."""
    from vids.trace import atomic_path

    page = render(trace, verdicts, th, title, meta).encode("utf-8")
    with atomic_path(path) as tmp:
        Path(tmp).write_bytes(page)
    return len(page)

