"""Augmentation, the detection metric and the training command (on a tiny generated dataset)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from harness.contract import HarnessError, ImageGrasp
from harness.learning import dataset
from harness.learning.labelling import ANGLE_BINS, ONE_WAY, SYMMETRIC, GraspLabels, angle_bin
from harness.learning.metrics import grasp_correct, jaccard, rectangle_polygon
from harness.learning.training import History, Recipe, Warp, random_warp, spread_bins, train, warp_image, warp_labels
from harness.trials.results import git_commit
from policies.registry import make_policy


def _labels(points, theta: float, width: float = 40.0, kind: int = ONE_WAY) -> GraspLabels:
    rows = np.array([p[1] for p in points], np.int16)
    cols = np.array([p[0] for p in points], np.int16)
    angles = np.zeros((len(points), ANGLE_BINS), bool)
    angles[:, angle_bin(theta)] = True
    if kind == SYMMETRIC:
        angles[:, angle_bin(theta + math.pi)] = True
    n = len(points)
    return GraspLabels(rows, cols, angles, np.full(n, width, np.float32), np.full(n, kind, np.int8),
                       np.full(n, theta, np.float32), np.zeros(n, np.int16))


@pytest.mark.parametrize("rotation_deg, flip, scale",
                         [(0, False, 1.0), (30, False, 1.0), (-20, True, 1.1), (90, True, 0.9)])
def test_a_warp_moves_labels_with_the_image_and_turns_their_arrows(rotation_deg, flip, scale):
    shape = (120, 160)
    image = np.zeros(shape, np.float32)
    source, tip = (90, 50), None
    theta = math.radians(20)
    # A bright dot where the label's arrow points, 15 px from the grasp point.
    tip = (source[0] + 15 * math.cos(theta), source[1] - 15 * math.sin(theta))
    image[round(tip[1]) - 1:round(tip[1]) + 2, round(tip[0]) - 1:round(tip[0]) + 2] = 1.0
    warp = Warp((80.0, 60.0), 101, math.radians(rotation_deg), scale, flip)
    targets = warp_labels(_labels([source], theta), shape, warp)
    warped = warp_image(image, warp)
    rows, cols = np.nonzero(targets.confidence)
    assert len(rows) >= 1
    row, col = rows.mean(), cols.mean()
    new_theta = (np.argmax(targets.angles[:, rows[0], cols[0]]) + 0.5) * 2 * math.pi / ANGLE_BINS
    assert targets.width_px[rows[0], cols[0]] == pytest.approx(40 * scale)
    # Following the moved arrow from the moved grasp point lands on the moved dot.
    far = 15 * scale
    u, v = col + far * math.cos(new_theta), row - far * math.sin(new_theta)
    bright_rows, bright_cols = np.nonzero(warped > 0.3)
    assert np.hypot(bright_cols.mean() - u, bright_rows.mean() - v) < 2.5


def test_a_spread_admits_the_neighbouring_bins_around_the_circle_and_nothing_else():
    angles = np.zeros((3, ANGLE_BINS), bool)
    angles[0, 0] = True  # wraps around to the last bins
    angles[1, [30, 90]] = True  # a symmetric label: both arrows spread
    spread = spread_bins(angles, 2)
    assert np.nonzero(spread[0])[0].tolist() == [0, 1, 2, ANGLE_BINS - 2, ANGLE_BINS - 1]
    assert np.nonzero(spread[1])[0].tolist() == [28, 29, 30, 31, 32, 88, 89, 90, 91, 92]
    assert not spread[2].any()
    assert np.array_equal(spread_bins(angles, 0), angles)
    assert angles.sum() == 3  # the labels themselves are left as they are


def test_the_softmax_angle_loss_trains_the_bins_order_and_a_flat_guess_is_no_resting_point():
    from harness.learning.training import loss_terms

    bins, size = ANGLE_BINS, 4
    labelled = torch.zeros(1, 1, size, size)
    labelled[0, 0, 1, 2] = 1.0
    admissible = torch.zeros(1, bins, size, size, dtype=torch.bool)
    admissible[0, [10, 70], 1, 2] = True  # a symmetric label
    target = {"confidence": labelled, "angles": admissible, "width": torch.zeros(1, 1, size, size)}
    recipe = Recipe("affga", angle_loss="softmax", loss_weights=(1.0, 1.0, 1.0))
    zeros = torch.zeros(1, 1, size, size)

    def angle_loss(logits):
        return float(loss_terms("affga", (zeros, logits, zeros), target, recipe)["angle"])

    flat = torch.zeros(1, bins, size, size)
    assert angle_loss(flat) == pytest.approx(math.log(bins), rel=1e-5)
    right, wrong = flat.clone(), flat.clone()
    right[0, 10, 1, 2] = right[0, 70, 1, 2] = 5.0
    wrong[0, 40, 1, 2] = wrong[0, 100, 1, 2] = 5.0
    assert angle_loss(right) < angle_loss(flat) < angle_loss(wrong)
    elsewhere = flat.clone()
    elsewhere[0, 40, 0, 0] = 50.0  # an unlabelled pixel is not counted
    assert angle_loss(elsewhere) == pytest.approx(math.log(bins), rel=1e-5)
    bce = Recipe("affga", loss_weights=(1.0, 1.0, 1.0))
    assert float(loss_terms("affga", (zeros, flat, zeros), target, bce)["angle"]) == pytest.approx(math.log(2))
    with pytest.raises(HarnessError, match="--angle-loss"):
        Recipe("affga", angle_loss="hinge")


@pytest.mark.parametrize("spread", [-1.0, 180.0])
def test_an_angle_spread_outside_a_half_turn_is_refused(spread):
    with pytest.raises(HarnessError, match="--angle-spread"):
        Recipe("affga", angle_spread_deg=spread)


def test_validation_sees_the_policys_centred_crop():
    warp = random_warp(Recipe("affga"), (480, 640), np.random.default_rng(0), train=False)
    assert warp == Warp((319.5, 239.5), 320)
    assert random_warp(Recipe("rectangle"), (480, 640), np.random.default_rng(0), train=False).size == 300


def test_jaccard_of_rectangles():
    a = rectangle_polygon(50, 50, 0.0, 40, 30)
    assert jaccard(a, a) == pytest.approx(1.0)
    assert jaccard(a, rectangle_polygon(200, 50, 0.0, 40, 30)) == 0.0
    assert jaccard(a, rectangle_polygon(70, 50, 0.0, 40, 30)) == pytest.approx(1 / 3)
    assert jaccard(a, rectangle_polygon(50, 50, math.pi / 2, 40, 30)) == pytest.approx(900 / 1500)


def test_a_grasp_is_correct_only_near_a_label_and_at_an_admissible_angle():
    labels = _labels([(100, 100), (101, 100)], theta=math.radians(10), width=40)
    assert grasp_correct(ImageGrasp(100, 100, math.radians(10), 40), labels)
    assert grasp_correct(ImageGrasp(110, 104, math.radians(35), 46), labels)
    assert not grasp_correct(ImageGrasp(100, 100, math.radians(55), 40), labels)  # 45 degrees off
    assert not grasp_correct(ImageGrasp(160, 100, math.radians(10), 40), labels)  # no label within 30 px
    assert not grasp_correct(ImageGrasp(100, 100, math.radians(190), 40), labels)  # one-way: wrong side
    assert grasp_correct(ImageGrasp(100, 100, math.radians(190), 40), labels, symmetric=True)  # rectangles
    assert not grasp_correct(ImageGrasp(100, 100, math.radians(10), 200), labels)  # Jaccard < 0.25


def test_training_data_never_comes_from_unknown_objects(tmp_path):
    with pytest.raises(HarnessError, match=r"holds unknown objects.*--evaluation-only"):
        dataset.generate(dataset.DatasetSpec("unknown", 2), tmp_path / "d")
    evaluation = tmp_path / "eval"
    evaluation.mkdir()
    (evaluation / dataset.MANIFEST).write_text(json.dumps({"spec": {"set_name": "unknown"}, "purpose": "evaluation"}))
    with pytest.raises(HarnessError, match="generated for evaluation only"):
        dataset.check_training_data(evaluation)
    sneaky = tmp_path / "sneaky"
    sneaky.mkdir()
    (sneaky / dataset.MANIFEST).write_text(json.dumps({"spec": {"set_name": "unknown"}, "purpose": "training"}))
    with pytest.raises(HarnessError, match="holds unknown objects"):
        dataset.check_training_data(sneaky)


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("data") / "train"
    dataset.generate(dataset.DatasetSpec("train", 10, seed=3, max_objects=3), root, workers=1, command="test")
    return root


@pytest.mark.slow
def test_generated_scenes_are_stored_reproducibly_and_labelled(tiny_dataset, tmp_path):
    files = dataset.scene_files(tiny_dataset)
    assert len(files) == 10
    assert [f.name for f in dataset.scene_files(tiny_dataset, "val")] == ["scene_000009.npz"]
    sample = dataset.load_sample(files[0])
    assert sample.observation.rgb.shape == (480, 640, 3)
    assert len(sample.labels) > 0
    labelled = sample.segmentation[sample.labels.rows, sample.labels.cols]
    assert (labelled >= 0).all()  # labels lie on objects
    train_names = {s.name for s in dataset.assets.load_object_set("train").objects}
    assert set(sample.objects) <= train_names
    again = dataset.make_scene_sample(dataset.DatasetSpec("train", 10, seed=3, max_objects=3), 0)
    assert np.array_equal(again.labels.rows, sample.labels.rows)
    assert dataset.show(sample).size == (640, 480)
    with pytest.raises(HarnessError, match="other settings"):
        dataset.generate(dataset.DatasetSpec("train", 10, seed=4, max_objects=3), tiny_dataset)


@pytest.mark.slow
def test_the_angle_loss_target_spreads_each_label_bin_to_its_neighbours(tiny_dataset):
    from harness.learning.training import SceneCrops

    files = dataset.scene_files(tiny_dataset, "val")
    plain, spread = (SceneCrops(files, Recipe("affga", angle_spread_deg=deg), train=False)[0][1] for deg in (0, 6))
    labelled = plain["confidence"][0] > 0
    assert labelled.any() and torch.equal(plain["confidence"], spread["confidence"])
    plain_bins, spread_bins_ = plain["angles"][:, labelled].sum(0), spread["angles"][:, labelled].sum(0)
    narrow = plain_bins < ANGLE_BINS  # any-angle labels have nothing to spread to
    # One 3-degree bin each side of every admissible bin, or fewer where two arrows' spreads meet.
    assert (spread_bins_[narrow] > plain_bins[narrow]).all() and (spread_bins_ <= 5 * plain_bins).all()
    assert (spread["angles"] | ~plain["angles"]).all()  # every label bin is still admissible


@pytest.mark.slow
def test_train_writes_a_loadable_checkpoint_with_its_card_and_resumes(tiny_dataset, tmp_path, monkeypatch):
    from harness.sim.scene import Scene
    from policies.registry import make_policy

    assert dataset.read_manifest(tiny_dataset)["jaws"]["file"] == dataset.JAWS
    assert dataset.stored_jaws(tiny_dataset).parts  # the hand parts the labels were converted with

    def no_scene(*args, **kwargs):
        raise AssertionError("training built a physics scene; it must read the dataset's stored jaws")

    monkeypatch.setattr(Scene, "__init__", no_scene)
    recipe = Recipe("rectangle", epochs=1, batch_size=2, crop=96, threads=1, select_by="image")
    out = tmp_path / "run"
    card = train(recipe, tiny_dataset, out, command="python -m harness train ...", progress=False)
    assert card["epoch"] == 1 and card["data_command"] == "test" and card["train_scenes"] == 9
    assert card["git_commit"] == git_commit()  # the code the weights came from
    assert (out / "rectangle.pt").is_file() and (out / "training_curve.png").is_file()
    policy = make_policy("rectangle", weights=str(out / "rectangle.pt"))
    assert policy.weights_sha256
    with pytest.raises(HarnessError, match="already holds a training run"):
        train(recipe, tiny_dataset, out, progress=False)
    with pytest.raises(HarnessError, match="another recipe"):
        train(Recipe("rectangle", epochs=2, batch_size=4, crop=96, select_by="image"), tiny_dataset, out, resume=True,
              progress=False)
    longer = Recipe("rectangle", epochs=2, batch_size=2, crop=96, threads=1, select_by="image")
    card = train(longer, tiny_dataset, out, resume=True, progress=False)
    assert [e["epoch"] for e in card["history"]] == [1, 2]
    assert all(e["git_commit"] == git_commit() for e in card["history"])  # each epoch names its code


@pytest.mark.slow
def test_the_kept_epoch_is_the_one_the_physics_check_rates_best(tiny_dataset, tmp_path):
    recipe = Recipe("rectangle", epochs=2, batch_size=2, crop=96, threads=1, physics_steps=2)
    out = tmp_path / "run"
    card = train(recipe, tiny_dataset, out, progress=False)
    history = card["history"]
    assert [e["physics"]["steps"] for e in history] == [4, 4]  # single and clutter5, two steps each
    best = max(history, key=lambda e: (e["physics"]["headline"], -e["val_loss"]))
    assert card["epoch"] == best["epoch"] and card["physics"] == best["physics"]
    assert "'train' objects" in card["selected_by"] and "seed 100" in card["selected_by"]
    rows = list((out / "physics" / "epoch-2" / "sets").glob("*.csv"))
    assert sorted(r.name for r in rows) == ["clutter5-rectangle-parallel-train-m5-s100.csv",
                                            "single-rectangle-parallel-train-m1-s100.csv"]
    for epoch in history:  # every epoch's weights stay, each with its own card, to be checked again
        weights = out / "epochs" / f"rectangle-epoch-{epoch['epoch']}.pt"
        epoch_card = json.loads(weights.with_suffix(".card.json").read_text())
        assert epoch_card["epoch"] == epoch["epoch"]
        assert epoch_card["physics"] == json.loads(json.dumps(epoch["physics"]))  # as JSON holds it
        assert make_policy("rectangle", weights=str(weights)).provenance().weights == str(weights)
    kept, shipped = (torch.load(path, weights_only=False)["state_dict"]
                     for path in (out / "epochs" / f"rectangle-epoch-{card['epoch']}.pt", out / "rectangle.pt"))
    assert _same_tensors(kept, shipped)  # the kept epoch's weights are the ones the run ships


@pytest.mark.slow
def test_a_recheck_runs_the_best_epochs_again_on_fresh_trials_and_keeps_the_best_there(tiny_dataset, tmp_path):
    recipe = Recipe("rectangle", epochs=3, batch_size=2, crop=96, threads=1, physics_steps=2)
    out = tmp_path / "run"
    first = train(recipe, tiny_dataset, out, progress=False)
    assert "recheck" not in first and not (out / "recheck").exists()
    rechecked = Recipe("rectangle", epochs=3, batch_size=2, crop=96, threads=1, physics_steps=2, recheck_top=2,
                       recheck_seeds=1, recheck_steps=3)
    card = train(rechecked, tiny_dataset, out, resume=True, progress=False, workers=2)  # no epoch trains again
    assert card["history"] == json.loads(json.dumps(first["history"]))
    ranked = sorted(first["history"], key=lambda e: (-e["physics"]["headline"], e["val_loss"]))[:2]
    figures = card["recheck"]["by_epoch"]
    assert list(figures) == [str(e["epoch"]) for e in ranked]  # the check's best two, its best first
    assert all(f["steps"] == 9 for f in figures.values())  # single, clutter5 and clutter10, three steps each
    kept = max(ranked, key=lambda e: (figures[str(e["epoch"])]["headline"], -ranked.index(e)))
    assert card["epoch"] == card["recheck"]["chosen"] == kept["epoch"]
    assert card["physics"] == json.loads(json.dumps(kept["physics"])) and "seeds 200-200" in card["selected_by"]
    rows = sorted(r.name for r in (out / "recheck" / f"epoch-{kept['epoch']}" / "sets").glob("*.csv"))
    assert rows == [f"{name}-rectangle-parallel-train-m{m}-s200.csv"
                    for name, m in (("clutter10", 10), ("clutter5", 5), ("single", 1))]
    kept_weights, shipped = (torch.load(path, weights_only=False) for path in
                             (out / "epochs" / f"rectangle-epoch-{kept['epoch']}.pt", out / "rectangle.pt"))
    assert _same_tensors(kept_weights["state_dict"], shipped["state_dict"])
    assert shipped["card"] == card == json.loads((out / "rectangle.card.json").read_text())
    assert make_policy("rectangle", weights=str(out / "rectangle.pt")).provenance().weights == str(out / "rectangle.pt")
    again = train(rechecked, tiny_dataset, out, resume=True, progress=False)  # the recheck's trials are kept
    assert again["recheck"]["by_epoch"] == figures


def test_a_recheck_needs_every_epochs_weights(tmp_path):
    from harness.learning.training import _rechecked

    history = History([{"epoch": 1, "val_metric": 0.5, "val_loss": 1.0, "physics": {"headline": 0.5}}])
    with pytest.raises(HarnessError, match=r"missing: .*rectangle-epoch-1\.pt"):
        _rechecked(Recipe("rectangle", recheck_top=1), tmp_path, history, 1, False, dict)
    with pytest.raises(HarnessError, match="recheck-top"):
        Recipe("rectangle", recheck_top=-1)


def _same_tensors(a, b) -> bool:
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same_tensors(a[k], b[k]) for k in a)
    return torch.equal(a, b) if isinstance(a, torch.Tensor) else a == b


def test_history_keeps_the_best_physics_epoch_and_breaks_ties_by_held_out_loss():
    epochs = [{"epoch": 1, "val_metric": 0.9, "val_loss": 1.0, "physics": {"headline": 0.5}},
              {"epoch": 2, "val_metric": 0.2, "val_loss": 0.9, "physics": {"headline": 0.7}},
              {"epoch": 3, "val_metric": 0.3, "val_loss": 0.8, "physics": {"headline": 0.7}}]
    assert History(epochs).best["epoch"] == 3
    assert [e["epoch"] for e in History(epochs).ranked()] == [3, 2, 1]
    assert History(epochs, "image").best["epoch"] == 1
    with pytest.raises(HarnessError, match="select-by"):
        Recipe("affga", select_by="loss")


@pytest.mark.parametrize("kind", ["affga", "triangle"])
def test_heads_start_at_the_label_priors(kind):
    import torch

    from harness.learning.training import set_output_priors
    from policies.learned import build_network

    torch.manual_seed(0)
    network = build_network(kind, channels=16).eval()
    set_output_priors(network, kind)
    with torch.no_grad():
        confidence, angles, _ = network(torch.zeros(1, 3, 64, 64))
    probability = torch.sigmoid(confidence) if kind == "affga" else torch.softmax(confidence, 1)[:, 1:]
    assert 0.005 < float(probability.median()) < 0.08
    assert 0.005 < float(torch.sigmoid(angles).median()) < 0.08
