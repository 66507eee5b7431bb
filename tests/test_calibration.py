"""A learned policy's width factor: chosen in physics on the calibration trials and written on its card."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest
import torch

from harness.contract import HarnessError
from harness.learning import calibration as calibration_module
from harness.learning.calibration import Calibration, calibrate, calibration_specs, choose, with_choice
from policies.learned import build_network
from policies.registry import make_policy


def _weights(path):
    torch.manual_seed(0)
    torch.save({"network": "rectangle", "backbone": "resnet18", "options": {},
                "state_dict": build_network("rectangle", "resnet18").state_dict(), "card": {}}, path)
    path.with_suffix(".card.json").write_text(json.dumps({"network": "rectangle", "epoch": 3}))
    return path


def test_the_best_headline_wins_and_a_tie_goes_to_the_factor_nearest_one():
    figures = {"1": {"headline": 0.70}, "1.3": {"headline": 0.84}, "1.45": {"headline": 0.75}}
    assert choose(figures) == "1.3"
    assert choose({"0.8": {"headline": 0.5}, "1": {"headline": 0.5}, "1.3": {"headline": 0.5}}) == "1"
    assert choose({"1.45": {"headline": 0.6}, "1.15": {"headline": 0.6}, "0.7": {"headline": 0.2}}) == "1.15"


def test_the_neutral_value_stays_unless_beaten_by_more_than_a_standard_error():
    def figure(rate, steps=160):
        return {"headline": rate, "steps": steps}

    # 94.3 against 96.2 % on 160 steps each: a standard error of the difference is 2.4 points
    assert choose({"1": figure(0.943), "1.5": figure(0.962), "1.25": figure(0.915)}) == "1"
    assert choose({"1": figure(0.898), "1.75": figure(0.962), "2": figure(0.909)}) == "1.75"
    assert choose({"1": figure(0.943), "1.5": figure(0.962)}, margin_se=0.5) == "1.5"
    assert choose({"1.15": figure(0.90), "1.3": figure(0.95)}) == "1.3"  # the neutral value untried: the best


def test_a_blur_tie_goes_to_the_released_codes_blur():
    figures = {"1": {"headline": 0.8}, "2": {"headline": 0.8}, "4": {"headline": 0.8}}
    assert choose(figures, neutral=2.0) == "2" and choose(figures) == "1"


@pytest.mark.parametrize(("option", "values", "match"), [
    ("widen", (1.0, 0.0), "widen must be a positive factor"), ("widen", (1.3, -1.0), "widen must be a positive"),
    ("widen", (1.0, 1.0), "widen values must differ"), ("blur", (2.0, -1.0), "blur must be zero or more pixels"),
    ("blur", (float("nan"),), "blur must be zero or more"), ("wider", (1.0, 0.8), "wider must be a factor of 1 or"),
    ("angles", (1.0, 2.5), "angles must be a whole number"), ("centre", (0.0, 2.0), "centre must be 0"),
    ("depth", (1.0,), "option must be one of")])
def test_bad_calibration_values_are_refused(option, values, match):
    with pytest.raises(HarnessError, match=match):
        Calibration(option, values)


def test_each_option_tries_its_own_values_unless_told():
    assert Calibration().values == (0.7, 0.85, 1.0, 1.15, 1.3, 1.45)
    assert Calibration("blur").values == (1.0, 2.0, 4.0, 6.0, 8.0) and Calibration("blur", (0.0, 3.0)).values == (0, 3)
    assert Calibration("wider").values == (1.0, 1.25, 1.5, 1.75)
    assert Calibration("angles").values == (1.0, 2.0, 3.0) and Calibration("centre").values == (0.0, 1.0)
    assert Calibration("deeper").values == (0.0, 1.0)


def test_every_factor_runs_the_same_trials_on_training_objects_only(tmp_path):
    weights = _weights(tmp_path / "gg.pt")
    calibration = Calibration()
    plain, wide = (calibration_specs("rectangle", ("parallel", "three-finger"), weights, f, calibration)
                   for f in (1.0, 1.3))
    assert [s.set_id for s in plain] == [s.set_id for s in wide] and len(plain) == 4
    assert {s.group for s in plain} == {"train"} and {s.seed for s in plain} == {101}
    assert dict(wide[0].policy_options) == {"weights": str(weights), "widen": "1.3", "fallback": "0"}
    blurred = calibration_specs("rectangle", ("parallel",), weights, 4.0, Calibration("blur"))
    assert dict(blurred[0].policy_options) == {"weights": str(weights), "blur": "4", "fallback": "0"}
    assert blurred[0].run_id == "blur-rectangle-4" and blurred[0].set_id == plain[0].set_id


def test_the_calibration_runs_the_protocols_it_is_told(tmp_path):
    weights = _weights(tmp_path / "gg.pt")
    wide = Calibration("deeper", protocols=("single", "clutter5", "clutter10"))
    specs = calibration_specs("rectangle", ("parallel",), weights, 1.0, wide)
    assert [s.protocol.name for s in specs] == ["single", "clutter5", "clutter10"]
    seeded = calibration_specs("rectangle", ("parallel",), weights, 1.0, replace(wide, seeds=2))
    assert [(s.protocol.name, s.seed) for s in seeded] == [("single", 101), ("single", 102), ("clutter5", 101),
                                                           ("clutter5", 102), ("clutter10", 101), ("clutter10", 102)]
    with pytest.raises(HarnessError, match="calibration seeds must be at least 1"):
        Calibration(seeds=0)
    reduced, full = (calibration_specs("rectangle", ("parallel",), weights, 1.0, replace(wide, full_quota=quota))
                     for quota in (False, True))
    assert [s.protocol.successes_per_object for s in reduced] == [3, 3, 3]
    assert [s.protocol.successes_per_object for s in full] == [10, 10, 10]  # the tables' quota
    for protocols in ((), ("single", "single")):
        with pytest.raises(HarnessError, match="calibration protocols must be named"):
            Calibration("deeper", protocols=protocols)
    with pytest.raises(HarnessError, match="no protocol 'clutter7'"):
        calibration_specs("rectangle", ("parallel",), weights, 1.0, Calibration(protocols=("clutter7",)))


def _record(chosen, grippers, by_hand=None):
    record = {"chosen": chosen, "grippers": list(grippers)}
    return {**record, "by_hand": {g: {"chosen": v} for g, v in by_hand.items()}} if by_hand else record


def test_a_calibration_of_one_hand_leaves_the_other_hands_value_alone():
    card = {"epoch": 3, "centre": 0.0, "centre_by_hand": {"three-finger": 1.0}}
    parallel = _record(1.0, ("parallel",), {"parallel": 1.0})
    one = with_choice(card, "centre", parallel)
    assert one["centre"] == 0.0 and one["centre_by_hand"] == {"three-finger": 1.0, "parallel": 1.0}
    assert one["centre_calibration_parallel"] == parallel and "centre_calibration" not in one
    assert card == {"epoch": 3, "centre": 0.0, "centre_by_hand": {"three-finger": 1.0}}  # a copy is written

    both = with_choice(one, "centre", _record(1.0, ("parallel", "three-finger"), {"parallel": 0.0,
                                                                                   "three-finger": 1.0}))
    assert both["centre"] == 1.0 and both["centre_by_hand"] == {"parallel": 0.0, "three-finger": 1.0}
    assert "centre_calibration_parallel" not in both and both["centre_calibration"]["chosen"] == 1.0
    pooled_only = with_choice(both, "centre", _record(0.0, ("parallel",)))  # no per_hand: the global value
    assert pooled_only["centre"] == 0.0 and "centre_by_hand" not in pooled_only
    assert with_choice(one, "centre", _record(1.0, ("three-finger", "parallel")))["centre"] == 1.0


def test_weights_without_a_card_are_refused(tmp_path):
    weights = _weights(tmp_path / "gg.pt")
    weights.with_suffix(".card.json").unlink()
    with pytest.raises(HarnessError, match="has no card"):
        calibrate("rectangle", ("parallel",), weights, tmp_path / "out")


@pytest.mark.slow
def test_calibration_writes_the_chosen_factor_and_every_factors_figures_on_the_card(tmp_path, monkeypatch):
    weights = _weights(tmp_path / "gg.pt")
    calibration = Calibration("widen", (1.0, 1.5), protocols=("smoke",), group="known",
                              successes_per_object=1, max_attempts=2, max_attempts_per_object=1)
    commits = iter(["abc", "def"])  # the checkout changes while the trials run
    monkeypatch.setattr(calibration_module, "git_commit", lambda: next(commits))
    record = calibrate("rectangle", ("parallel",), weights, tmp_path / "out", calibration, command="calibrate it")
    assert (record["git_commit"], record["git_commit_at_end"]) == ("abc", "def")
    monkeypatch.undo()
    card = json.loads(weights.with_suffix(".card.json").read_text())
    assert card["epoch"] == 3  # what training wrote stays
    assert card["widen_calibration"] == record
    assert set(record["by_widen"]) == {"1", "1.5"} and all(f["steps"] == 2 for f in record["by_widen"].values())
    assert card["widen"] == record["chosen"] == float(choose(record["by_widen"]))
    assert record["command"] == "calibrate it" and record["calibration"]["protocols"] == ["smoke"]
    assert set(record["by_widen"]["1.5"]["by_set"]) == {"smoke / parallel"}
    assert make_policy("rectangle", weights=str(weights)).widen == card["widen"]
    manifest = json.loads((tmp_path / "out" / "widen-1.5" / "manifest.json").read_text())
    assert manifest["policy_provenance"]["settings"]["widen"] == 1.5

    blur = calibrate("rectangle", ("parallel",), weights, tmp_path / "out",
                     Calibration("blur", (0.0, 2.0), protocols=("smoke",), group="known", successes_per_object=1,
                                 max_attempts=2, max_attempts_per_object=1), neutral=2.0, per_hand=True)
    card = json.loads(weights.with_suffix(".card.json").read_text())
    assert card["widen_calibration"] == record and card["blur_calibration_parallel"] == blur  # the first stays
    assert blur["with"] == {"widen": card["widen"]} and set(blur["by_blur"]) == {"0", "2"}
    by_hand = blur["by_hand"]["parallel"]  # one hand: its own choice is the pooled one, written for it alone
    assert card["blur_by_hand"] == {"parallel": blur["chosen"]} and by_hand["chosen"] == blur["chosen"]
    assert "blur" not in card and "blur_calibration" not in card
    assert {v: f["headline"] for v, f in blur["by_blur"].items()} == by_hand["headline"]
    policy = make_policy("rectangle", weights=str(weights))
    assert (policy.widen, policy.by_hand["blur"]) == (card["widen"], card["blur_by_hand"])
    again = calibrate("rectangle", ("parallel",), weights, tmp_path / "out", calibration, resume=True)
    assert "git_commit_at_end" not in again  # the same checkout from start to end
    assert again["with"] == {"blur_by_hand": card["blur_by_hand"]}  # the card beside the option
    manifest = json.loads((tmp_path / "out" / "blur-0" / "manifest.json").read_text())
    assert manifest["policy_provenance"]["settings"] == {"candidates": "all", "widen": card["widen"], "blur": 0.0,
                                                         "wider": 1.0, "angles": 1.0, "centre": 0.0,
                                                         "deeper": 0.0, "fallback": 0}
