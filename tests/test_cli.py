from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from harness.cli import main


@pytest.mark.slow
def test_scene_command_writes_the_observation_and_says_where(tmp_path, capsys):
    out = tmp_path / "scene"
    assert main(["scene", "--objects", "2", "--set", "known", "--seed", "3", "--out", str(out)]) == 0
    assert str(out) in capsys.readouterr().out
    depth = np.load(out / "depth.npy")
    assert depth.dtype == np.float32 and depth.shape == (480, 640)
    assert np.asarray(Image.open(out / "rgb.png")).shape == (480, 640, 3)
    segmentation = np.asarray(Image.open(out / "segmentation.png"))
    assert set(np.unique(segmentation)) == {0, 1, 2}
    description = json.loads((out / "scene.json").read_text())
    assert len(description["objects"]) == 2 and all(o["in_bin"] for o in description["objects"])


def test_bad_input_gives_a_message_not_a_traceback(tmp_path, capsys):
    assert main(["scene", "--set", "nope", "--out", str(tmp_path / "x")]) == 2
    assert "unknown object set 'nope'" in capsys.readouterr().err
    assert main(["scene", "--set", "adversarial", "--objects", "9", "--out", str(tmp_path / "y")]) == 2
    assert "cannot place 9" in capsys.readouterr().err
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


def test_a_label_axis_that_is_not_a_length_is_refused_before_any_scene(tmp_path, capsys):
    out = tmp_path / "data"
    assert main(["dataset", "generate", "--scenes", "1", "--out", str(out), "--axis-half-length", "0"]) == 2
    assert "--axis-half-length" in capsys.readouterr().err and not out.exists()


def test_every_pixel_and_the_axis_reach_the_labeller():
    import argparse

    from harness.cli import _label_settings
    from harness.learning.labelling import LabelSettings

    given = _label_settings(argparse.Namespace(every_pixel=True, axis_half_length=0.015), LabelSettings())
    assert given.every_pixel and given.axis_half_length_m == 0.015
    assert _label_settings(argparse.Namespace(every_pixel=False, axis_half_length=None), LabelSettings()) == \
        LabelSettings()


@pytest.mark.slow
def test_assets_fidelity_measures_every_object_of_a_set_and_writes_the_table(tmp_path, capsys):
    import pandas as pd

    out = tmp_path / "fidelity.csv"
    assert main(["assets", "fidelity", "--sets", "adversarial", "--out", str(out)]) == 0
    table = pd.read_csv(out)
    assert len(table) == 5 and set(table["set"]) == {"adversarial"}
    assert (table["rays"] > 0).all() and table["hull_in_front"].between(0, 1).all()
    assert (table["deep_in_front"] <= table["hull_in_front"]).all()
    assert "in front of the visual surface" in capsys.readouterr().out


def test_assets_list_shows_every_default_set(capsys):
    assert main(["assets", "list"]) == 0
    out = capsys.readouterr().out
    for name in ("known", "unknown", "train", "common", "adversarial"):
        assert name in out


def test_hands_to_verify_or_execute_with_are_checked_before_any_scene(tmp_path, capsys):
    out = tmp_path / "d"
    assert main(["dataset", "generate", "--scenes", "1", "--out", str(out), "--verify-also", "parallel"]) == 2
    assert "--verify-also needs --verify" in capsys.readouterr().err
    assert main(["dataset", "generate", "--scenes", "1", "--out", str(out), "--verify", "--verify-also", "nope"]) == 2
    assert "unknown gripper 'nope'" in capsys.readouterr().err
    assert main(["dataset", "precision", "--scenes", "1", "--execute-with", "nope",
                 "--out", str(tmp_path / "p.csv")]) == 2
    assert "unknown gripper 'nope'" in capsys.readouterr().err
    assert not out.exists() and not (tmp_path / "p.csv").exists()


def test_reproduce_passes_its_policy_options_to_every_set_and_refuses_a_bad_one_before_any_work(
        tmp_path, capsys, monkeypatch):
    from harness.trials import reproduce

    seen = []
    monkeypatch.setattr(reproduce, "run_campaign", lambda specs, out, **kwargs: seen.extend(specs) or 1 / 0)
    out = tmp_path / "t"
    with pytest.raises(ZeroDivisionError):
        main(["reproduce", "table4b", "--policy", "triangle", "--policy-option", "blur=2", "--out", str(out)])
    assert seen and all(dict(s.policy_options) == {"blur": "2"} for s in seen)
    assert main(["reproduce", "table4b", "--policy", "oracle", "--policy-option", "blur=2",
                 "--out", str(tmp_path / "u")]) == 2
    assert "does not take ['blur']" in capsys.readouterr().err and not (tmp_path / "u").exists()
