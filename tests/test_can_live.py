"""Live CAN on python-can's virtual bus: no frame lost, samples and alarms equal offline.

A thread replays the embedded RAV4 drive (its powertrain channel, can0) onto a
virtual bus at 10x real time; the live decoder reads the other end.
"""

from __future__ import annotations

import itertools
import json
import threading
import time

import can
import numpy as np
import pandas as pd
import pytest

import vids
from vids.can import ingest, ingest_frames, read_frames, resolve_setup
from vids.can.live import LiveDecoder, monitor_bus, replay, run_bus
from vids.can.rav4 import RAV4_CAR, RAV4_LOG
from vids.cli import main

SPEED = 10.0
_ids = itertools.count()


def channel_name() -> str:
    return f"vids-test-{next(_ids)}-{time.monotonic_ns()}"


@pytest.fixture(scope="module")
def can0_frames():
    return [m for m in read_frames(RAV4_LOG) if m.channel == "can0"]


def replay_in_thread(frames, channel, preserve=True, wait_for_listeners=1):
    """Start a thread that waits until ``wait_for_listeners`` buses listen, then replays."""
    from can.interfaces import virtual

    stop = threading.Event()
    result = {}

    def play():
        tx = can.Bus(interface="virtual", channel=channel, preserve_timestamps=preserve)
        try:
            deadline = time.monotonic() + 30
            while len(virtual.channels.get(channel, ())) < wait_for_listeners + 1 and time.monotonic() < deadline:
                time.sleep(0.01)
            result["sent"] = replay(tx, frames, speed=SPEED)
        finally:
            tx.shutdown()
            stop.set()

    thread = threading.Thread(target=play, daemon=True)
    thread.start()
    return thread, stop, result


class Recorder(LiveDecoder):
    """A live decoder that also keeps the frames it was fed, as received."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.received = []

    def feed(self, msg):
        self.received.append(msg)
        return super().feed(msg)


def test_live_samples_equal_offline_ingest_at_10x(can0_frames):
    channel = channel_name()
    rx = can.Bus(interface="virtual", channel=channel)
    thread, stop, result = replay_in_thread(can0_frames, channel)
    live = LiveDecoder.for_car(RAV4_CAR)
    samples = []
    try:
        report = run_bus(rx, live, samples.append, stop=stop)
    finally:
        rx.shutdown()
    thread.join()
    assert result["sent"] == report.frames == len(can0_frames) == 53_800  # no frame lost
    assert report.stopped_by == "stop" and report.wall_s > 60 / SPEED * 0.9
    offline = ingest(RAV4_LOG, car=RAV4_CAR)
    live_trace = pd.DataFrame(samples)[list(offline.trace.columns)]
    pd.testing.assert_frame_equal(live_trace, offline.trace)
    assert live.t_start == offline.report.t_start
    assert report.kinds == {k: v for k, v in offline.report.kinds.items() if v and k != "other_channel"}


def test_live_on_the_bus_clock_equals_ingest_of_the_received_frames(can0_frames):
    """Without preserved timestamps the bus stamps frames on arrival; the grid follows that clock."""
    frames = can0_frames[:12_000]  # about 13 s of driving
    live = Recorder(resolve_setup(RAV4_CAR))
    channel = channel_name()
    rx = can.Bus(interface="virtual", channel=channel)
    thread, stop, result = replay_in_thread(frames, channel, preserve=False)
    samples = []
    try:
        run_bus(rx, live, samples.append, stop=stop)
    finally:
        rx.shutdown()
    thread.join()
    assert len(live.received) == result["sent"] == len(frames)
    assert live.received[0].timestamp > 1e9  # wall-clock stamps, not the log's
    offline = ingest_frames(live.received, resolve_setup(RAV4_CAR), channel=None).trace
    pd.testing.assert_frame_equal(pd.DataFrame(samples)[list(offline.columns)], offline)


@pytest.fixture(scope="module")
def model_and_frames(can0_frames):
    trace = ingest(RAV4_LOG, car=RAV4_CAR).trace
    model = vids.train([trace[trace.t < 40.0]], seed=0)
    t_split = can0_frames[0].timestamp + 40.0
    return model, [m for m in can0_frames if m.timestamp >= t_split]


def _low_threshold(model, offline):
    """A threshold low enough that the clean drive raises some alarms (something to compare)."""
    s1 = model.detect(offline).s1.to_numpy()
    return float(np.quantile(s1, 0.8))


def test_live_alarms_equal_offline_detect(model_and_frames):
    model, frames = model_and_frames
    setup = resolve_setup(RAV4_CAR)
    offline = ingest_frames(frames, setup, rate_hz=model.sample_rate, channel=None).trace
    threshold = _low_threshold(model, offline)
    expected = model.detect(offline, threshold=threshold)
    assert 0 < expected.alarm.sum() < len(expected)

    channel = channel_name()
    rx = can.Bus(interface="virtual", channel=channel)
    thread, stop, result = replay_in_thread(frames, channel)
    verdicts = []
    try:
        report = monitor_bus(rx, LiveDecoder(setup, model.sample_rate), model.monitor(threshold=threshold),
                             lambda sample, v: verdicts.append((sample["t"], v)), stop=stop)
    finally:
        rx.shutdown()
    thread.join()
    assert report.live.frames == result["sent"] == len(frames)
    assert report.verdicts == len(expected) and report.alarms == int(expected.alarm.sum())
    np.testing.assert_array_equal([t for t, _ in verdicts], expected.t.to_numpy())
    np.testing.assert_array_equal([int(v.alarm) for _, v in verdicts], expected.alarm.to_numpy())
    np.testing.assert_allclose([v.s1 for _, v in verdicts], expected.s1.to_numpy(), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose([v.s2 for _, v in verdicts], expected.s2.to_numpy(), rtol=1e-9, atol=1e-12)


def test_cli_monitor_logs_the_same_alarms(model_and_frames, tmp_path, capsys):
    model, frames = model_and_frames
    frames = frames[: len(frames) // 2]  # 10 s of driving, 1 s at 10x
    model_path, log = tmp_path / "rav4.vids", tmp_path / "alarms.jsonl"
    model.save(model_path)
    offline = ingest_frames(frames, resolve_setup(RAV4_CAR), rate_hz=model.sample_rate, channel=None).trace
    threshold = _low_threshold(model, offline)
    expected = model.detect(offline, threshold=threshold)

    channel = channel_name()
    thread, _, result = replay_in_thread(frames, channel)
    code = main(["monitor", "--model", str(model_path), "--bus", "virtual", "--channel", channel,
                 "--car", RAV4_CAR, "--log", str(log), "--duration", "3", "--threshold", repr(threshold)])
    thread.join()
    assert code == 0 and result["sent"] == len(frames)
    records = [json.loads(line) for line in log.read_text().splitlines()]
    assert all(r["alarm"] == 1 for r in records)
    got = [r["t"] for r in records]
    want = expected.t[expected.alarm == 1].round(9).tolist()
    assert got == want and len(got) > 0
    err = capsys.readouterr().err
    assert f"monitor: {len(frames)} frames" in err and "stopped by duration" in err


def test_cli_monitor_bad_bus_is_a_user_error(model_and_frames, tmp_path, capsys):
    model, _ = model_and_frames
    model_path = tmp_path / "m.vids"
    model.save(model_path)
    code = main(["monitor", "--model", str(model_path), "--bus", "no-such-interface", "--channel", "can0",
                 "--car", RAV4_CAR, "--duration", "0.1"])
    assert code == 2
    assert "cannot open CAN bus no-such-interface:can0" in capsys.readouterr().err
