"""Training profiles: the paper's settings by default, the robust profile, keyword overrides, bad options."""

import json
import zipfile

import numpy as np
import pytest

from _plant import drive, trained_model
import vids
from vids.errors import SpecError
from vids.pipeline.profiles import PROFILES


def test_robust_is_the_default_profile():
    from vids.pipeline.profiles import DEFAULT_PROFILE

    assert DEFAULT_PROFILE == "robust"


def test_vids_train_says_which_switches_the_robust_profile_turns_on(capsys):
    """Every switch, the alarm tests' included, is offered, and its help says what the robust profile does."""
    from vids.cli import main
    from vids.commands.train import SWITCHES
    from vids.pipeline.alarms import ALARM_TESTS

    assert set(ALARM_TESTS) <= set(SWITCHES)
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    robust = PROFILES["robust"].settings
    for name, what in SWITCHES.items():
        said = "on" if robust.get(name) else "off"
        assert f"{' '.join(what.split())} (robust: {said})" in text, name


def test_paper_profile_keeps_the_papers_settings():
    model = trained_model(profile="paper")
    d = model.detector
    assert model.profile == "paper"
    assert d.gamma == 0.04 and tuple(d.w1) == (0.0, 0.01, 1.0)
    assert np.array_equal(np.asarray(d.w2), np.diag([0.0, 0.01, 1.0]))
    assert model.adapt.enabled and model.adapt.learning_rate == 1e-3 and model.adapt.s_rate == 10.0
    assert not model.gating.enabled
    assert d.false_alarm_rate is None and d.false_alarms_per_hour == 1.0
    assert model.training["profile"] == "paper"
    assert model.training["calibration"]["ukf-mlp"]["rule"] == "false_alarms_per_hour"


def test_robust_profile_settings():
    model = trained_model(profile="robust")
    d = model.detector
    assert model.profile == "robust" and d.gamma == 0.0 and d.window == 2 and tuple(d.w1) == (0.5, 0.01, 1.0)
    assert model.adapt.learning_rate == 1e-4
    assert model.gating.gates().tolist() == [8.0, 8.0, 0.0] and model.gating.releases().tolist() == [2.5] * 3
    assert set(PROFILES["robust"].settings) <= set(vids.pipeline.training._KEYS)


def test_keywords_override_the_profile(tmp_path):
    model = trained_model(profile="robust", gamma=0.02, gate=5.0, false_alarm_rate=0.01, epochs=30)
    assert model.detector.gamma == 0.02 and model.gating.gates().tolist() == [5.0] * 3
    assert model.profile == "robust" and model.detector.window == 2
    assert model.training["calibration"]["ukf-mlp"]["rule"] == "false_alarm_rate"
    path = tmp_path / "m.vids"
    model.save(path)
    with zipfile.ZipFile(path) as zf:
        header = json.loads(zf.read("header.json"))
    assert header["profile"] == "robust" and header["gamma"] == 0.02 and header["false_alarm_rate"] == 0.01
    assert header["gating"] == {"gate": [5.0, 5.0, 5.0], "release": [2.5, 2.5, 2.5]}
    assert header["format_version"] == 3


@pytest.mark.parametrize("config,message", [
    ({"profile": "fast"}, "unknown profile 'fast'"),
    ({"gate": -1.0}, "gate must be >= 0"),
    ({"gate": (1.0, 2.0)}, "one number or three"),
    ({"gate_release": 0.0}, "gate_release must be positive"),
    ({"false_alarms_per_hour": 0.0}, "false alarms per hour must be positive"),
    ({"window": 1}, "at least 2 samples"),
    ({"cross_folds": 1}, "cross_folds must be an integer of at least 2"),
    ({"cross_folds": 2.5}, "cross_folds must be an integer of at least 2"),
])
def test_bad_options_are_spec_errors(config, message):
    with pytest.raises(SpecError, match=message):
        vids.train([drive(30.0, seed=1)], epochs=2, **config)
