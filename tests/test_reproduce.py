"""`vids reproduce` end to end on a small protocol: files, schema, determinism."""

from __future__ import annotations

import json
import pytest

from vids.cli import main
from vids.report.protocol import ATTACKS, VARIANTS, Protocol
from vids.report.reproduce import run_reproduce
from vids.report.vehicles import VehicleProtocol, blame_matrix, vehicles_markdown

TINY = Protocol(train_duration=90.0, presets=("urban", "highway"), test_seeds=(1,), test_duration=45.0,
                normal_seeds=(500,), normal_duration=60.0,
                vehicles=VehicleProtocol(train_duration=200.0, test_seeds=(1,), test_duration=45.0,
                                         normal_duration=60.0, presets=("urban",), families=("dos-speed",),
                                         vehicles=("drawn:3",)))  # a drawn car, as --vehicles drawn:3


def _strip_timing(obj):
    """Drop wall-clock fields (they differ between runs); everything else must be identical."""
    if isinstance(obj, dict):
        return {k: _strip_timing(v) for k, v in obj.items()
                if k != "timing" and not k.endswith("seconds")}
    if isinstance(obj, list):
        return [_strip_timing(v) for v in obj]
    return obj


@pytest.fixture(scope="module")
def tiny_results():
    return run_reproduce(TINY, progress=lambda m: None)["results"]


def test_results_cover_every_attack_and_variant(tiny_results):
    assert set(tiny_results["attacks"]) == set(ATTACKS)
    ev = tiny_results["vehicles"]["drawn:3"]
    assert set(ev["attacks"]) == {"dos-speed"} and ev["attacks"]["dos-speed"]["vids"]["observable"] > 0
    md = vehicles_markdown(tiny_results["vehicles"])  # a drawn car is named as asked for, and described
    assert md.startswith("## The vehicles asked for") and "### drawn:3\n\nA drawn car, 1.14 t, electric" in md
    blame = blame_matrix(tiny_results["vehicles"])  # the confusion over channels: a zeroed speed blames the speed
    assert blame["dos-speed"]["n"] > 0 and blame["dos-speed"]["speed"] >= 0.8
    assert "### Which channel the alarms blame" in md
    for block in tiny_results["attacks"].values():
        assert set(block["variants"]) == set(VARIANTS)
        for d in block["variants"].values():
            assert d["schema"] == "vids.evaluation/1"
            f1 = d["optimal"]["confusion"]["f1"]
            assert f1 is not None and 0.0 <= f1 <= 1.0
            # the optimal threshold is the best of the sweep, so it is at least the calibrated F1
            cal = d["at_threshold"]["f1"] or 0.0
            assert f1 >= cal - 1e-12
            assert d["per_seed"]["optimal_f1"]["n"] == len(TINY.test_seeds)
    assert set(tiny_results["normal"]) == set(VARIANTS)


def test_cli_quick_writes_tables_json_and_figures_and_is_deterministic(tmp_path, capsys, monkeypatch, tiny_results):
    import vids.report
    from vids.report import FULL, QUICK

    # --quick is a smaller run of the same protocol; the CLI's files are checked on the tiny one (43 s -> 10 s)
    assert QUICK.test_duration < FULL.test_duration and len(QUICK.test_seeds) < len(FULL.test_seeds)
    assert QUICK.vehicles.test_duration <= FULL.vehicles.test_duration
    monkeypatch.setattr(vids.report, "QUICK", TINY)
    out = tmp_path / "out"
    assert main(["reproduce", "--quick", "-o", str(out)]) == 0  # in process: the CLI tests run its entry point
    assert "[" in capsys.readouterr().err  # progress lines
    results = json.loads((out / "results.json").read_text())
    md = (out / "results.md").read_text()
    assert "Optimal threshold" in md and "0.8826" in md  # the paper's F1 beside ours
    for name in ATTACKS:
        for fig in ("fig2", "fig3", "fig4"):
            png = out / f"{fig}_{name}.png"
            assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(results["figures"]) == 3 * len(ATTACKS)
    # a second run of the same protocol and seed (the fixture's) gives the same results
    del results["figures"]
    assert json.dumps(_strip_timing(results), sort_keys=True) == json.dumps(
        _strip_timing(json.loads(json.dumps(tiny_results, default=str))), sort_keys=True)


def test_cli_refuses_an_unknown_vehicle_before_any_work(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["reproduce", "--quick", "--vehicles", "van,bus", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown vehicle 'bus'" in err and not out.exists()
    assert main(["reproduce", "--quick", "--vehicles", " , ", "-o", str(out)]) == 2
    assert "at least one vehicle" in capsys.readouterr().err and not out.exists()
