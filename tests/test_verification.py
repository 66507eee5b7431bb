"""Labels verified in physics: probes spread along the region, pixels follow their nearest probe."""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import replace

import numpy as np
import pytest

from harness.learning import dataset
from harness.learning.labelling import ANGLE_BINS, SYMMETRIC, GraspLabels, label_observation
from harness.learning.verification import probe_rows, verify_labels
from harness.sim import assets
from harness.sim.world import build_world


def _strip(length: int, obj: int = 0) -> GraspLabels:
    """A labelled region one pixel high along the image's u axis."""
    cols = np.arange(length, dtype=np.int16)
    return GraspLabels(np.full(length, 50, np.int16), cols, np.zeros((length, ANGLE_BINS), bool),
                       np.full(length, 30, np.float32), np.full(length, SYMMETRIC, np.int8),
                       np.zeros(length, np.float32), np.full(length, obj, np.int16))


def test_probes_spread_along_the_region_at_its_quantiles():
    labels = _strip(60)
    rows = np.arange(60)[::-1]  # order of rows does not matter
    assert sorted(labels.cols[probe_rows(labels, rows, 3)].tolist()) == [10, 30, 50]
    assert labels.cols[probe_rows(labels, rows, 1)].tolist() == [30]
    assert len(probe_rows(labels, rows[:1], 4)) == 1  # never more probes than pixels


def test_select_keeps_the_chosen_rows_of_every_field():
    labels = _strip(6)
    kept = labels.select(np.array([True, False, True, False, False, True]))
    assert kept.cols.tolist() == [0, 2, 5] and kept.angles.shape == (3, ANGLE_BINS) and len(kept.width_px) == 3


@pytest.mark.slow
def test_verified_labels_are_those_near_a_successful_rehearsal_and_the_scene_is_untouched():
    specs = assets.load_object_set("train").objects[:4]
    with build_world(specs, "three-finger", rng=np.random.default_rng(2)) as world:
        scene, executor = world.scene, world.executor
        assert executor is not None and world.gripper is not None
        observation, segmentation = world.camera.observe(), world.camera.segmentation()
        jaws = world.gripper.jaws()
        labels = label_observation(observation, segmentation, jaws, scene.arena.floor_z)
        before, steps = scene.save_state(), scene.physics_steps
        result = verify_labels(labels, observation, segmentation, executor, jaws, scene.arena.floor_z, probes=2)
        np.testing.assert_array_equal(scene.save_state(), before)
        assert scene.physics_steps > steps  # the rehearsals ran
    objects = np.unique(labels.object_index)
    assert sum(result.outcomes.values()) == len(result.probes) <= 2 * len(objects)
    assert len(result.labels) == int(result.kept.sum()) and result.outcomes["success"] >= 1
    # A kept pixel's nearest probe on its object succeeded; so every object keeps all or part of its labels
    # exactly when one of its probes succeeded.
    for obj in objects:
        on_object = labels.object_index == obj
        probes = [p for p in result.probes if on_object[p]]
        if not result.kept[on_object].any():
            assert probes  # dropped only after rehearsing
    assert set(zip(result.labels.rows.tolist(), result.labels.cols.tolist(), strict=True)) <= set(
        zip(labels.rows.tolist(), labels.cols.tolist(), strict=True))


@pytest.mark.slow
def test_a_verified_dataset_records_its_rehearsals_even_across_an_interruption(tmp_path):
    root = tmp_path / "data"
    spec = dataset.DatasetSpec("train", 2, seed=5, max_objects=2, verify_probes=1)
    manifest = dataset.generate(spec, root, command="test")
    assert manifest["spec"]["verify_probes"] == 1
    assert 1 <= sum(manifest["rehearsals"].values()) <= 4
    # A run stopped after its scenes were stored, before the manifest counted them; then resumed with more.
    (root / dataset.MANIFEST).write_text(json.dumps({k: v for k, v in manifest.items() if k != "rehearsals"}))
    resumed = dataset.generate(replace(spec, scenes=3), root, command="test")
    per_scene = [dataset.load_sample(path).rehearsals for path in dataset.scene_files(root)]
    assert len(per_scene) == 3
    assert resumed["rehearsals"] == dict(sum(per_scene, Counter()).most_common())
    assert sum(resumed["rehearsals"].values()) > sum(per_scene[2].values())  # the first two scenes still count


@pytest.mark.slow
def test_label_precision_executes_verified_labels_other_than_the_probes(monkeypatch):
    from harness.learning import label_precision, verification

    probed: list[tuple[int, int]] = []
    verify = verification.verify_labels

    def recording(labels, *args, **kwargs):
        result = verify(labels, *args, **kwargs)
        probed.extend((int(labels.cols[r]), int(labels.rows[r])) for r in result.probes)
        return result

    monkeypatch.setattr(verification, "verify_labels", recording)
    rows = label_precision.measure("train", scenes=2, per_scene=3, seed=1, verify_probes=1)
    assert len(rows) >= 1 and probed
    assert not set(zip(rows["u"].astype(int), rows["v"].astype(int), strict=True)) & set(probed)
    assert label_precision.summarize(rows).loc["all", "labels"] == len(rows)
