"""Learned policies: checkpoints load or fail clearly, and each network runs end to end.

The checkpoints here are untrained (made by the test): they prove the plumbing from weights to
executed grasps, not any success rate.
"""

from __future__ import annotations

import re
from dataclasses import replace

import numpy as np
import pytest
import torch

from harness.contract import HarnessError, PolicyError
from harness.trials import protocols
from harness.trials.campaign import run_campaign
from harness.trials.results import FAILURE_TYPES
from harness.trials.runner import SetSpec
from policies.learned import build_network, load_checkpoint
from policies.registry import make_policy


def _checkpoint(path, kind: str, backbone: str = "resnet18"):
    torch.manual_seed(0)
    options = {} if kind == "rectangle" else {"channels": 64}
    network = build_network(kind, backbone, **options)
    torch.save({"network": kind, "backbone": backbone, "options": options, "state_dict": network.state_dict(),
                "card": {"note": "untrained"}}, path)
    return path


def test_missing_wrong_or_mismatched_weights_are_explained(tmp_path):
    with pytest.raises(HarnessError, match=r"no weights at .*nowhere.pt: pass --weights"):
        make_policy("affga", weights=str(tmp_path / "nowhere.pt"))
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(HarnessError, match="not a readable checkpoint"):
        load_checkpoint(tmp_path / "junk.pt", "affga")
    gg = _checkpoint(tmp_path / "gg.pt", "rectangle")
    with pytest.raises(HarnessError, match="holds a 'rectangle' network, not 'affga'"):
        load_checkpoint(gg, "affga")
    state = build_network("affga", "resnet18").state_dict()
    torch.save({"network": "affga", "backbone": "resnet34", "state_dict": state}, tmp_path / "mismatch.pt")
    with pytest.raises(HarnessError, match="do not match the affga network"):
        load_checkpoint(tmp_path / "mismatch.pt", "affga")


@pytest.mark.slow
@pytest.mark.parametrize("gripper", ["three-finger", "parallel"])
@pytest.mark.parametrize("policy", ["affga", "triangle", "rectangle"])
def test_each_network_policy_runs_end_to_end_in_smoke(tmp_path, policy, gripper):
    weights = _checkpoint(tmp_path / f"{policy}.pt", policy)
    loaded = make_policy(policy, weights=str(weights))
    assert loaded.weights == str(weights) and len(loaded.weights_sha256) == 64
    spec = SetSpec(protocols.load("smoke", {"max_attempts": "2"}), policy, gripper, "known", 0,
                   policy_options=(("weights", str(weights)),))
    result = run_campaign([spec], tmp_path / "run", show_progress=False)
    assert len(result.trials) == 2
    assert set(result.trials["outcome"]) <= {"success", *FAILURE_TYPES} - {"invalid", "policy_error"}


def test_packed_weights_and_bf16_inference_stay_close_to_the_float_network(tmp_path):
    import numpy as np

    from policies.learned import pack_state_dict, resolve_precision, unpack_state_dict

    torch.manual_seed(0)
    network = build_network("rectangle").eval()
    restored = build_network("rectangle").eval()
    restored.load_state_dict(unpack_state_dict(pack_state_dict(network.state_dict())))
    x = torch.randn(1, 1, 300, 300)
    with torch.no_grad():
        reference = network(x)
        for a, b in zip(reference, restored(x), strict=True):
            assert float((a - b).abs().max()) < 0.02 * float(a.abs().max()) + 1e-4
        with torch.autocast("cpu", dtype=torch.bfloat16):
            for a, b in zip(reference, network(x), strict=True):
                assert np.allclose(a.numpy(), b.float().numpy(), atol=0.02 * float(a.abs().max()) + 1e-3)
    assert resolve_precision("fp32", "cpu") == "fp32" and resolve_precision("auto", "cuda") == "bf16"
    with pytest.raises(HarnessError, match="precision must be"):
        resolve_precision("fp8", "cpu")


@pytest.mark.parametrize("kind", ["affga", "triangle", "rectangle"])
def test_shipped_weights_load_by_default_and_say_how_they_were_made(kind):
    import json

    from policies.learned import WEIGHTS_DIR

    path = WEIGHTS_DIR / f"{kind}.pt"
    assert path.stat().st_size < 20e6
    policy = make_policy(kind)
    assert policy.weights == str(path)
    card = json.loads(path.with_suffix(".card.json").read_text())
    assert card["network"] == kind
    assert card["training_command"].startswith("python -m harness train --policy " + kind)
    assert card["data_command"].startswith("python -m harness dataset generate --set train")
    for key in ("train_scenes", "val_scenes", "epoch", "val_metric"):
        assert card[key] is not None
    assert card["recipe"]["seed"] is not None and card["data_spec"]["seed"] is not None
    assert torch.load(path, weights_only=False)["card"]["val_metric"] == card["val_metric"]
    from harness.learning.calibration import choose

    calibration = card["widen_calibration"]  # the width factor was chosen by the calibration command
    assert calibration["command"].startswith("python -m harness calibrate --policy " + kind)
    assert card["widen"] == calibration["chosen"] == float(choose(calibration["by_widen"])) == policy.widen
    assert calibration["calibration"]["group"] == "train"


def _shifted(policy, grasps, top, left):
    """A policy's candidates in the crop, shifted into the image with its own widen and wider."""
    from policies.postprocess import Candidates

    return policy._shift(Candidates.of(grasps), top, left, {"widen": policy.widen, "wider": policy.wider}).grasps()


def test_widen_scales_every_proposed_width_and_nothing_else(tmp_path):
    from harness.contract import ImageGrasp

    weights = str(_checkpoint(tmp_path / "gg.pt", "rectangle"))
    crop_grasps = [ImageGrasp(10.0, 20.0, 0.5, 40.0, confidence=0.9), ImageGrasp(30.0, 5.0, 2.0, 12.0, confidence=0.7)]
    plain = _shifted(make_policy("rectangle", weights=weights), crop_grasps, 90, 170)
    wide = _shifted(make_policy("rectangle", weights=weights, widen=1.3), crop_grasps, 90, 170)
    assert [g.width_px for g in wide] == pytest.approx([1.3 * g.width_px for g in plain])
    assert [(g.u, g.v, g.theta, g.confidence) for g in wide] == [(g.u, g.v, g.theta, g.confidence) for g in plain]
    assert (plain[0].u, plain[0].v, plain[0].width_px) == (180.0, 110.0, 40.0)  # to the image, width as predicted
    with pytest.raises(HarnessError, match="widen must be a positive factor"):
        make_policy("rectangle", weights=weights, widen=0)


def test_wider_tries_each_candidate_wider_at_the_same_pixel_before_the_next_one(tmp_path):
    from harness.contract import ImageGrasp
    from harness.trials.conversion import Conversion
    from harness.trials.trial import select_grasp

    weights = str(_checkpoint(tmp_path / "gg.pt", "rectangle"))
    crop = [ImageGrasp(10.0, 20.0, 0.5, 40.0, confidence=0.9), ImageGrasp(30.0, 5.0, 2.0, 12.0, confidence=0.8)]
    grasps = _shifted(make_policy("rectangle", weights=weights, wider=1.5), crop, 0, 0)
    assert [(g.u, g.width_px) for g in grasps] == [(10, 40), (10, 60), (30, 12), (30, 18)]
    tried = []

    def refuse(grasp):
        tried.append(grasp.width_px)
        return Conversion(None, "refused")

    assert select_grasp(grasps, refuse, 0.5)[0] is None and tried == [40, 60, 12, 18]
    assert _shifted(make_policy("rectangle", weights=weights), crop, 0, 0) == crop  # 1: the candidates as they are
    with pytest.raises(HarnessError, match="rectangle: wider must be a factor of 1 or more"):
        make_policy("rectangle", weights=weights, wider=0.9)


def test_angles_and_centre_take_whole_numbers_and_angles_only_networks_with_angle_bins(tmp_path):
    triangle = str(_checkpoint(tmp_path / "tri.pt", "triangle"))
    assert make_policy("triangle", weights=triangle, angles="2").provenance().settings["angles"] == 2.0
    with pytest.raises(HarnessError, match="triangle: angles must be a whole number, 1 or more"):
        make_policy("triangle", weights=triangle, angles=1.5)
    with pytest.raises(HarnessError, match="triangle: angles must be a whole number"):
        make_policy("triangle", weights=triangle, angles=0)
    with pytest.raises(HarnessError, match=re.escape("triangle: centre must be 0 (off) or 1 (on)")):
        make_policy("triangle", weights=triangle, centre=2)
    assert make_policy("triangle", weights=triangle, centre="1").provenance().settings["centre"] == 1.0
    rectangle = _checkpoint(tmp_path / "gg.pt", "rectangle")
    with pytest.raises(HarnessError, match="rectangle: angles must be 1, since rectangle's network predicts no angle"):
        make_policy("rectangle", weights=str(rectangle), angles=2)
    rectangle.with_suffix(".card.json").write_text('{"angles_by_hand": {"parallel": 2}}')
    with pytest.raises(HarnessError, match=r"gg\.card\.json: angles must be 1"):
        make_policy("rectangle", weights=str(rectangle))


def test_the_weights_card_sets_the_default_widen_and_the_manifest_records_it(tmp_path):
    import json
    from pathlib import Path

    import policies

    weights = _checkpoint(tmp_path / "tri.pt", "triangle")
    assert make_policy("triangle", weights=str(weights)).widen == 1.0  # no card
    weights.with_suffix(".card.json").write_text(json.dumps({"widen": 1.3}))
    policy = make_policy("triangle", weights=str(weights))
    assert policy.widen == 1.3 and policy.provenance().settings["widen"] == 1.3
    assert make_policy("triangle", weights=str(weights), widen=1.0).widen == 1.0  # an option wins
    shipped = json.loads((Path(policies.__file__).parent / "weights" / "triangle.card.json").read_text())
    settings = make_policy("triangle").provenance().settings  # the shipped weights, with their card
    assert settings["widen"] == shipped["widen"] and settings["deeper"] == shipped["deeper"] == 1.0
    weights.with_suffix(".card.json").write_text(json.dumps({"widen": -1}))
    with pytest.raises(HarnessError, match=r"tri.card.json: widen must be a positive factor"):
        make_policy("triangle", weights=str(weights))


@pytest.mark.parametrize(("kind", "released"), [("affga", 1.0), ("triangle", 1.0), ("rectangle", 2.0)])
def test_the_confidence_blur_is_the_released_codes_the_cards_or_the_options_and_reaches_the_read_out(
        tmp_path, monkeypatch, kind, released):
    import json

    from harness.contract import CameraIntrinsics, JawGeometry, Observation
    from policies import postprocess

    weights = _checkpoint(tmp_path / f"{kind}.pt", kind)
    assert make_policy(kind, weights=str(weights)).blur == released  # no card
    weights.with_suffix(".card.json").write_text(json.dumps({"blur": 4.0}))
    policy = make_policy(kind, weights=str(weights))
    assert policy.blur == 4.0 and policy.provenance().settings["blur"] == 4.0
    assert make_policy(kind, weights=str(weights), blur="0").blur == 0.0  # an option wins, as the CLI passes it
    read_with = []
    for name in ("oar_read", "triangle_read", "rectangle_read"):
        monkeypatch.setattr(postprocess, name,
                            lambda *args, sigma, **kwargs: read_with.append(sigma) or postprocess.Candidates.empty())
    observation = Observation(np.zeros((480, 640, 3), np.uint8), np.full((480, 640), 0.8, np.float32),
                              CameraIntrinsics(), np.eye(4), 0.0)
    jaws = JawGeometry(d1=0.021, d2=0.083, jaw_thickness=0.02, max_opening=0.124, reach_below_tcp=0.0166)
    assert policy.plan(observation, jaws) == [] and read_with == [4.0, released]  # then the released read-out
    with pytest.raises(HarnessError, match="blur must be zero or more pixels"):
        make_policy(kind, weights=str(weights), blur=-1)
    weights.with_suffix(".card.json").write_text(json.dumps({"blur": "nan"}))
    with pytest.raises(HarnessError, match=rf"{kind}.card.json: blur must be zero or more pixels"):
        make_policy(kind, weights=str(weights))


def test_a_card_calibrated_per_hand_reads_out_for_the_hand_it_plans_for(tmp_path, monkeypatch):
    import json

    from harness.contract import CameraIntrinsics, ImageGrasp, JawGeometry, Observation
    from policies import postprocess

    weights = _checkpoint(tmp_path / "affga.pt", "affga")
    weights.with_suffix(".card.json").write_text(json.dumps(
        {"widen": 1.2, "blur": 2.0, "blur_by_hand": {"parallel": 4.0}, "widen_by_hand": {"three-finger": 0.9}}))
    policy = make_policy("affga", weights=str(weights))
    assert policy.provenance().settings["blur_by_hand"] == {"parallel": 4.0}
    read_with = []
    grasp = ImageGrasp(1.0, 1.0, 0.0, 10.0, confidence=0.9)
    monkeypatch.setattr(postprocess, "oar_read",
                        lambda *args, sigma, **kwargs: read_with.append(sigma) or postprocess.Candidates.of([grasp]))
    observation = Observation(np.zeros((480, 640, 3), np.uint8), np.full((480, 640), 0.8, np.float32),
                              CameraIntrinsics(), np.eye(4), 0.0)
    widths = {}
    for hand in ("parallel", "three-finger", ""):
        jaws = JawGeometry(d1=0.021, d2=0.083, jaw_thickness=0.02, max_opening=0.124, reach_below_tcp=0.0166,
                           hand=hand)
        widths[hand] = policy.plan(observation, jaws)[0].width_px
    assert read_with[::2] == [4.0, 2.0, 2.0]  # a hand the card has no value for gets the pooled one
    assert read_with[1::2] == [1.0, 1.0, 1.0]  # each followed by the released read-out (the fallback)
    assert widths == pytest.approx({"parallel": 12.0, "three-finger": 9.0, "": 12.0})
    assert make_policy("affga", weights=str(weights), blur=1).by_hand["blur"] == {}  # an option wins for every hand
    weights.with_suffix(".card.json").write_text(json.dumps({"blur_by_hand": {"parallel": -2}}))
    with pytest.raises(HarnessError, match=r"blur_by_hand, parallel\): blur must be zero or more pixels"):
        make_policy("affga", weights=str(weights))


def test_a_gathered_map_reads_as_the_whole_map_converted():
    # The angle map is converted to numpy only at the candidates' pixels: the same values as converting it whole.
    from policies.learned import _Gathered

    tensor = torch.randn(120, 40, 50).to(torch.bfloat16)
    rows, cols = np.array([0, 7, 39, 7]), np.array([49, 3, 0, 3])
    gathered = _Gathered(tensor)
    assert gathered.shape == (120, 40, 50)
    whole = tensor.float().numpy()
    np.testing.assert_array_equal(gathered[:, rows, cols], whole[:, rows, cols])
    again_rows, again_cols = np.array([7, 1, 39, 2, 1]), np.array([3, 1, 0, 2, 1])  # read before, and new
    np.testing.assert_array_equal(gathered[:, again_rows, again_cols], whole[:, again_rows, again_cols])
    np.testing.assert_array_equal(gathered[:, rows, cols], whole[:, rows, cols])
    np.testing.assert_array_equal(gathered[:, np.array([], int), np.array([], int)], whole[:, :0, 0])
    np.testing.assert_array_equal(gathered[3], whole[3])  # any other index: converted where indexed


def test_each_read_out_setting_defaults_to_the_released_read_out(tmp_path):
    from policies.learned import released_setting

    gg = make_policy("rectangle", weights=str(_checkpoint(tmp_path / "gg.pt", "rectangle")))
    tri = make_policy("triangle", weights=str(_checkpoint(tmp_path / "tri.pt", "triangle")))
    assert [released_setting(gg, name) for name in ("widen", "blur", "wider", "angles", "centre", "deeper")] == [
        1, 2, 1, 1, 0, 0]
    assert released_setting(tri, "blur") == 1.0
    assert (tri.widen, tri.blur, tri.wider, tri.angles, tri.centre) == (1.0, 1.0, 1.0, 1.0, 0.0)  # no card
    with pytest.raises(HarnessError, match="heuristic is not a network policy"):
        released_setting(make_policy("heuristic"), "blur")


def test_the_fallback_follows_every_primary_candidate_and_is_tried_only_once_all_are_refused():
    from harness.contract import ImageGrasp
    from harness.trials.conversion import Conversion
    from harness.trials.trial import select_grasp
    from policies.learned import with_fallback
    from policies.postprocess import Candidates

    primary = [ImageGrasp(1.0, 1.0, 0.0, 10.0, confidence=0.9), ImageGrasp(2.0, 1.0, 0.0, 10.0, confidence=0.6)]
    fallback = [ImageGrasp(3.0, 1.0, 0.0, 10.0, confidence=0.95), ImageGrasp(1.0, 1.0, 0.0, 10.0, confidence=0.8),
                ImageGrasp(4.0, 1.0, 0.0, 10.0, confidence=0.7), ImageGrasp(5.0, 1.0, 0.0, 10.0, confidence=0.55)]
    merged = with_fallback(Candidates.of(primary), Candidates.of(fallback)).grasps()
    assert [g.u for g in merged] == [1.0, 2.0, 3.0, 4.0, 5.0]  # a grasp the primary has is not repeated
    assert merged[:2] == primary and all(0.5 < g.confidence < 0.6 for g in merged[2:])
    assert merged[4].confidence == 0.55  # never more confident than it was
    tried: list[float] = []
    assert select_grasp(merged, lambda g: tried.append(g.u) or Conversion(None, "refused"), 0.5, reasons=10)[0] is None
    assert tried == [1.0, 2.0, 3.0, 4.0, 5.0]  # the primary first, then the fallback in its own order
    assert with_fallback(Candidates.empty(), Candidates.of(fallback)).grasps() == fallback  # as it reads
    sized = Candidates.of([replace(g, jaw_sizes_px=(8.0, 20.0)) for g in fallback])
    with pytest.raises(PolicyError, match="cannot follow"):  # one read-out's jaw sizes, another's
        with_fallback(Candidates.of(primary), sized)


def test_a_hand_whose_read_out_is_calibrated_away_from_the_released_one_falls_back_to_it(tmp_path, monkeypatch):
    import json

    from harness.contract import CameraIntrinsics, ImageGrasp, JawGeometry, Observation
    from policies import postprocess

    weights = _checkpoint(tmp_path / "affga.pt", "affga")
    weights.with_suffix(".card.json").write_text(json.dumps({"blur_by_hand": {"parallel": 4.0}}))
    monkeypatch.setattr(postprocess, "oar_read", lambda *args, sigma, **kwargs: postprocess.Candidates.of([
        ImageGrasp(sigma, 1.0, 0.0, 10.0, confidence=0.9)]))
    observation = Observation(np.zeros((480, 640, 3), np.uint8), np.full((480, 640), 0.8, np.float32),
                              CameraIntrinsics(), np.eye(4), 0.0)

    def read(hand, **options):
        jaws = JawGeometry(d1=0.021, d2=0.083, jaw_thickness=0.02, max_opening=0.124, reach_below_tcp=0.0166,
                           hand=hand)
        policy = make_policy("affga", weights=str(weights), **options)
        return [(g.u - 160, g.confidence) for g in policy.plan(observation, jaws)]  # the crop's corner undone

    parallel = read("parallel")
    assert [u for u, _ in parallel] == [4.0, 1.0] and parallel[1][1] < parallel[0][1]  # blur 4, then the released 1
    assert read("three-finger") == [(1.0, 0.9)]  # its read-out is the released one: nothing to fall back to
    assert [u for u, _ in read("parallel", fallback="0")] == [4.0]
    with pytest.raises(HarnessError, match=re.escape("affga: fallback must be 0 (off) or 1 (on)")):
        make_policy("affga", weights=str(weights), fallback=2)


def test_asked_again_a_network_policy_reads_every_angle_less_what_it_planned(tmp_path, monkeypatch):
    from harness.contract import CameraIntrinsics, ImageGrasp, JawGeometry, Observation
    from policies import postprocess

    modes = []

    def read(*args, angle_modes, **kwargs):
        modes.append(angle_modes)
        thetas = (0.0, np.pi, np.pi / 2)[:1 if angle_modes == 1 else 3]
        return postprocess.Candidates.of([ImageGrasp(1.0, 1.0, t, 10.0, confidence=0.9 - t / 10) for t in thetas])

    monkeypatch.setattr(postprocess, "oar_read", read)
    observation = Observation(np.zeros((480, 640, 3), np.uint8), np.full((480, 640), 0.8, np.float32),
                              CameraIntrinsics(), np.eye(4), 0.0)
    jaws = JawGeometry(d1=0.021, d2=0.083, jaw_thickness=0.02, max_opening=0.124, reach_below_tcp=0.0166)
    policy = make_policy("affga", weights=str(_checkpoint(tmp_path / "affga.pt", "affga")))
    policy.reset(np.random.default_rng(0))
    assert [g.theta for g in policy.plan(observation, jaws)] == [0.0]
    assert [g.theta for g in policy.plan_again(observation, jaws)] == [np.pi, np.pi / 2]  # not 0 again, best first
    assert modes == [1, postprocess.EVERY_ANGLE]
    policy.reset(np.random.default_rng(1))  # a new step: the maps are not kept; read again, nothing planned
    assert [g.theta for g in policy.plan_again(observation, jaws)] == [0.0, np.pi, np.pi / 2]
    unasked = make_policy("affga", weights=str(tmp_path / "affga.pt"), fallback=0)
    assert unasked.plan(observation, jaws) and unasked.plan_again(observation, jaws) == []
    rectangle = make_policy("rectangle", weights=str(_checkpoint(tmp_path / "gg.pt", "rectangle")))
    assert rectangle.plan_again(observation, jaws) == []  # no angle bins to read again


def test_training_and_calibration_measure_each_read_out_without_the_fallback(tmp_path):
    from harness.learning.calibration import Calibration, calibration_specs
    from policies.learned import policy_for_network

    assert not policy_for_network("rectangle", build_network("rectangle"), "cpu").fallback
    specs = calibration_specs("affga", ("parallel",), tmp_path / "w.pt", 4.0, Calibration(option="blur"))
    assert specs and all(dict(spec.policy_options)["fallback"] == "0" for spec in specs)
    assert make_policy("rectangle", weights=str(_checkpoint(tmp_path / "gg.pt", "rectangle"))).fallback
    # deeper chooses among every candidate the policy proposes, the fallback's too: measured as the tables run it
    deeper = calibration_specs("affga", ("parallel",), tmp_path / "w.pt", 1.0, Calibration(option="deeper"))
    assert deeper and all("fallback" not in dict(spec.policy_options) for spec in deeper)


def test_a_card_can_ask_the_harness_to_take_shallow_grasps_last_for_one_hand(tmp_path):
    import json

    from harness.contract import JawGeometry

    weights = _checkpoint(tmp_path / "affga.pt", "affga")
    weights.with_suffix(".card.json").write_text(json.dumps({"deeper_by_hand": {"parallel": 1}}))

    def jaws(hand):
        return JawGeometry(d1=0.021, d2=0.083, jaw_thickness=0.02, max_opening=0.124, reach_below_tcp=0.0166, hand=hand)

    policy = make_policy("affga", weights=str(weights))
    assert policy.defers_shallow_grasps(jaws("parallel")) and not policy.defers_shallow_grasps(jaws("three-finger"))
    assert not make_policy("affga", weights=str(weights), deeper="0").defers_shallow_grasps(jaws("parallel"))
    assert policy.provenance().settings["deeper_by_hand"] == {"parallel": 1.0}
    assert make_policy("affga", weights=str(weights), deeper=10).defers_shallow_grasps(jaws("three-finger")) == 10
    message = "affga: deeper must be a whole number of depth steps, 0 (off) to 10"
    for bad in (11, 2.5, -1):
        with pytest.raises(HarnessError, match=re.escape(message)):
            make_policy("affga", weights=str(weights), deeper=bad)
