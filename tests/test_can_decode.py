"""DBC loading, mappings and per-frame decoding (vids.can.dbc / mapping / decode)."""

from __future__ import annotations

import math
import tomllib

import can
import cantools
import opendbc
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from opendbc.car.toyota.toyotacan import toyota_checksum as opendbc_toyota_checksum

from vids.can import CARS, compile_plan, decode_frame, format_mapping, load_dbc, load_mapping, parse_mapping
from vids.can.cars import TOYOTA_2017_MAPPING, find_car
from vids.can.dbc import find_opendbc, resolve_includes, toyota_checksum
from vids.can.decode import KINDS, FrameDecoder
from vids.can.logs import read_frames
from vids.can.rav4 import RAV4_LOG
from vids.errors import InputError, VidsError

DB_NAME = "opendbc:toyota_new_mc_pt"


def _signals(db):
    return {
        (m.frame_id, m.name, m.length): sorted(
            (s.name, s.start, s.length, s.byte_order, s.is_signed, s.scale, s.offset) for s in m.signals
        )
        for m in db.messages
    }


def test_includes_resolve_like_opendbcs_generator():
    """Our import resolution gives the same database as opendbc's own generator."""
    ours = load_dbc(DB_NAME)
    reference = cantools.database.load_string(
        opendbc.get_generated_dbcs()["toyota_new_mc_pt_generated"], database_format="dbc", strict=False
    )
    assert _signals(ours) == _signals(reference)
    assert {"KINEMATICS", "SPEED", "BRAKE_MODULE", "GAS_PEDAL", "PCM_CRUISE"} <= {m.name for m in ours.messages}


def test_include_cycle_and_missing_import_are_clear(tmp_path):
    (tmp_path / "a.dbc").write_text('CM_ "IMPORT b.dbc";\nBO_ 1 A: 8 X\n')
    (tmp_path / "b.dbc").write_text('CM_ "IMPORT a.dbc";\n')
    with pytest.raises(InputError, match="cycle: a.dbc -> b.dbc -> a.dbc"):
        resolve_includes(tmp_path / "a.dbc")
    (tmp_path / "c.dbc").write_text('CM_ "IMPORT nothere.dbc";\n')
    with pytest.raises(InputError, match="imported by c.dbc"):
        resolve_includes(tmp_path / "c.dbc")
    with pytest.raises(VidsError, match="did you mean"):
        find_opendbc("toyota_new_mc_ptt")


def test_user_dbc_file_with_imports_loads(tmp_path):
    (tmp_path / "_base.dbc").write_text(
        'VERSION ""\n\nNS_ :\n\nBS_:\n\nBU_: X\n\nBO_ 256 SPD: 2 X\n SG_ V : 7|16@0+ (0.01,0) [0|655] "km/h" X\n'
    )
    (tmp_path / "car.dbc").write_text('CM_ "IMPORT _base.dbc";\n')
    db = load_dbc(tmp_path / "car.dbc")
    assert db.get_message_by_name("SPD").decode(b"\x03\xe8") == {"V": 10.0}


def test_toyota_checksum_equals_opendbc_on_real_frames():
    frames = [m for m, _ in zip(read_frames(RAV4_LOG), range(3000)) if m.channel == "can0"]
    assert len(frames) > 1000
    for m in frames:
        data = bytearray(m.data)
        assert toyota_checksum(m.arbitration_id, bytes(data)) == opendbc_toyota_checksum(m.arbitration_id, None, data)


def test_builtin_mapping_compiles_and_round_trips_through_toml(tmp_path):
    plan = compile_plan(TOYOTA_2017_MAPPING, load_dbc(DB_NAME))
    assert sorted(plan.mapped) == sorted(("throttle", "brake", "steer", "speed", "yaw_rate", "accel"))
    assert {hex(f) for f in plan.messages} == {"0x24", "0x25", "0xaa", "0x2c1", "0x224"}
    path = tmp_path / "m.toml"
    path.write_text(format_mapping(TOYOTA_2017_MAPPING))
    assert load_mapping(path) == TOYOTA_2017_MAPPING
    assert all(car.mapping == TOYOTA_2017_MAPPING for car in CARS.values())


@settings(max_examples=40, deadline=None)
@given(
    message=st.one_of(st.integers(0, 0x7FF), st.sampled_from(["SPEED", "KINEMATICS"])),
    signals=st.lists(st.sampled_from(["A", "B_1", "C"]), min_size=1, max_size=3, unique=True),
    scale=st.floats(-5, 5, allow_nan=False).filter(lambda x: x != 0),
    sign=st.sampled_from([1, -1]),
    offset=st.floats(-3, 3, allow_nan=False),
    combine=st.sampled_from(["mean", "sum"]),
)
def test_format_mapping_round_trips(message, signals, scale, sign, offset, combine):
    table = {"message": message, "signals": signals, "combine": combine, "unit": "deg/s",
             "scale": scale, "sign": sign, "offset": offset}
    m = parse_mapping({"channel": "can1", "stale_after": 0.5, "yaw_rate": table})
    again = parse_mapping(tomllib.loads(format_mapping(m)))
    assert again.source("yaw_rate").signals == m.source("yaw_rate").signals
    assert again.channel == "can1" and again.stale_after == 0.5
    if len(signals) > 1:
        assert again == m


@pytest.mark.parametrize(
    "text, match",
    [
        ('[sped]\nmessage = "SPEED"\nsignal = "SPEED"\n', "column 'sped': not a trace column .did you mean 'speed'"),
        ('[speed]\nmesage = "SPEED"\nsignal = "SPEED"\n', "unknown key 'mesage' .did you mean 'message'"),
        ('[speed]\nmessage = "SPEED"\nsignal = "SPEED"\nunit = "furlong/fortnight"\n', "unknown unit 'furlong/fortnight' for speed"),
        ('[steer]\nmessage = "X"\nsignal = "A"\nunit = "deg"\n', "needs full_scale"),
        ('[speed]\nmessage = "SPEED"\nsignal = "SPEED"\nsignals = ["SPEED"]\n', "exactly one of 'signal' or 'signals'"),
        ('[speed]\nmessage = "SPEED"\nsignal = "SPEED"\nsign = 2\n', "sign must be 1 or -1"),
        ('[speed]\nmessage = "SPEED"\nsignal = "SPEED"\ncombine = "max"\n', "combine must be one of mean, sum"),
        ('[speed]\nmessage = "SPEED"\nsignal = "SPEED"\nfull_scale = 3\n', "full_scale applies to the normalised commands"),
        ('checksum = "crc99"\n[speed]\nmessage = "SPEED"\nsignal = "SPEED"\n', "unknown checksum family 'crc99'"),
        ('channel = "can0"\n', "feeds no column"),
        ("[speed\n", "not valid TOML"),
    ],
)
def test_bad_mapping_files_name_the_file_and_column(tmp_path, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(InputError, match=match) as err:
        load_mapping(path)
    assert str(err.value).startswith(str(path))


@pytest.mark.parametrize(
    "table, match",
    [
        ({"message": "SPED", "signal": "SPEED"}, "no message 'SPED' .did you mean 'SPEED'"),
        ({"message": "SPEED", "signal": "SPEEED"}, "SPEED has no signal 'SPEEED' .did you mean 'SPEED'"),
        ({"message": 0x7FE, "signal": "X"}, "no message 0x7FE"),
    ],
)
def test_mapping_checked_against_the_dbc(table, match):
    m = parse_mapping({"speed": table}, source="m.toml")
    with pytest.raises(InputError, match=match):
        compile_plan(m, load_dbc(DB_NAME))


def test_unit_defaults_to_the_dbc_and_converts():
    db = load_dbc(DB_NAME)
    plan = compile_plan(parse_mapping({"speed": {"message": "SPEED", "signal": "SPEED"}}), db)
    frame = can.Message(arbitration_id=0xB4, data=bytes.fromhex("000000001D0B7A5E"), is_extended_id=False)
    result = decode_frame(plan, frame)
    assert result.kind == "decoded"
    (index, value, clipped), = result.updates
    assert plan.columns[index] == "speed" and not clipped
    assert value == pytest.approx(0x0B7A * 0.01 / 3.6)  # SPEED: 16 bits at bit 47, 0.01 km/h


def _frame(fid, hexdata, channel="can0", **kw):
    return can.Message(arbitration_id=fid, data=bytes.fromhex(hexdata), channel=channel, is_extended_id=False, **kw)


def test_every_frame_lands_in_exactly_one_kind():
    plan = compile_plan(find_car("toyota-rav4-2017").mapping, load_dbc(DB_NAME))
    good_gas = "0014DF14BBCA3A91"  # a real GAS_PEDAL frame with a valid checksum
    bad_gas = good_gas[:-2] + "00"
    frames = {
        "decoded": _frame(0x2C1, good_gas),
        "checksum_failed": _frame(0x2C1, bad_gas),
        "undecodable": _frame(0x2C1, "0014"),  # 2 of 8 bytes
        "unknown_id": _frame(0x7AB, "00"),
        "unmapped": _frame(0xB4, "000000001D0B7A5E"),  # SPEED: in the DBC, not in the mapping
        "other_channel": _frame(0x2C1, good_gas, channel="can2"),
        "error_or_remote": can.Message(arbitration_id=0x2C1, is_remote_frame=True, channel="can0", is_extended_id=False),
    }
    decoder = FrameDecoder(plan)
    for kind, frame in frames.items():
        assert decode_frame(plan, frame).kind == kind
        decoder.decode(frame)
    # a 29-bit identifier with the number of an 11-bit message is another message
    extended = can.Message(arbitration_id=0x2C1, data=bytes.fromhex(good_gas), channel="can0", is_extended_id=True)
    assert decode_frame(plan, extended).kind == "unknown_id"
    assert set(decoder.counts.kinds) == set(KINDS)
    assert decoder.counts.total == len(frames) == len(KINDS)
    assert decoder.counts.failed_by_message == {"GAS_PEDAL": 2}


def test_commands_are_clipped_and_counted():
    m = parse_mapping({"steer": {"message": "STEER_ANGLE_SENSOR", "signal": "STEER_ANGLE", "full_scale": 30.0},
                       "throttle": {"message": "GAS_PEDAL", "signal": "GAS_PEDAL"}})
    plan = compile_plan(m, load_dbc(DB_NAME))
    decoder = FrameDecoder(plan)
    # STEER_ANGLE raw 12-bit signed at bit 3: 0x050 = 80 -> 120 deg -> 4.0 of full scale -> 1.0
    updates = decoder.decode(_frame(0x25, "0050000000000000"))
    assert [(plan.columns[i], v, c) for i, v, c in updates] == [("steer", 1.0, True)]
    updates = decoder.decode(_frame(0x25, "0FB0000000000000"))  # -80 raw -> -120 deg
    assert [(v, c) for _, v, c in updates] == [(-1.0, True)]
    assert decoder.counts.clipped["steer"] == 2
    gas = decoder.decode(_frame(0x2C1, "0014DF14BBCA3A91"))
    assert gas[0][1] == pytest.approx(0x3A * 0.5 / 100)  # GAS_PEDAL % -> fraction
    assert math.isfinite(gas[0][1])
