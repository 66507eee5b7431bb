"""Labels verified in physics: probes spread along the region, pixels follow their nearest probe."""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import replace

import numpy as np
import pytest

from harness.contract import HarnessError
from harness.learning import dataset
from harness.learning.labelling import ANGLE_BINS, SYMMETRIC, GraspLabels, label_observation
from harness.learning.verification import probe_rows, verify_labels
from harness.sim import assets
from harness.sim.world import build_world, twin_world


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
        result = verify_labels(labels, observation, segmentation, world, jaws, scene.arena.floor_z, probes=2)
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
def test_a_twin_world_holds_the_same_objects_where_they_lie_with_another_hand():
    specs = assets.load_object_set("train").objects[:3]
    with build_world(specs, "three-finger", rng=np.random.default_rng(4)) as world:
        world.scene.park(1)
        world.scene.active.discard(1)
        with twin_world(world, "parallel") as twin:
            assert twin.gripper is not None and twin.gripper.name == "parallel"
            for index in range(len(specs)):
                here, there = world.scene.qpos_adr[index], twin.scene.qpos_adr[index]
                np.testing.assert_allclose(twin.scene.data.qpos[there:there + 7], world.scene.data.qpos[here:here + 7],
                                           atol=1e-12)
            assert twin.scene.active == world.scene.active == {0, 2}
            before = world.scene.save_state()
            twin.scene.step(50)
            np.testing.assert_array_equal(world.scene.save_state(), before)  # its physics is its own


@pytest.mark.slow
def test_labels_verified_with_a_second_hand_are_those_both_hands_grasp(monkeypatch):
    """A probe counts as a success only if every hand succeeds with it; the second hand rehearses only
    what the first succeeded with, in its own twin of the scene."""
    from harness.trials import rehearsal

    specs = assets.load_object_set("train").objects[:4]
    with build_world(specs, "three-finger", rng=np.random.default_rng(2)) as world:
        assert world.gripper is not None
        observation, segmentation = world.camera.observe(), world.camera.segmentation()
        jaws = world.gripper.jaws()
        labels = label_observation(observation, segmentation, jaws, world.scene.arena.floor_z)
        alone = verify_labels(labels, observation, segmentation, world, jaws, world.scene.arena.floor_z, probes=2)
        hands: list[str] = []
        rehearse = rehearsal.Rehearsals.__call__

        def recording(self, grasp, *args, **kwargs):
            hands.append(self.executor.gripper.name)
            return rehearse(self, grasp, *args, **kwargs)

        monkeypatch.setattr(rehearsal.Rehearsals, "__call__", recording)
        before = world.scene.save_state()
        both = verify_labels(labels, observation, segmentation, world, jaws, world.scene.arena.floor_z, probes=2,
                             also=("parallel",))
        np.testing.assert_array_equal(world.scene.save_state(), before)
    assert both.probes == alone.probes
    assert hands.count("parallel") == alone.outcomes["success"]  # only the first hand's successes go on
    parallel = {k.removeprefix("parallel: "): v for k, v in both.outcomes.items() if k.startswith("parallel: ")}
    assert sum(parallel.values()) == alone.outcomes["success"]
    assert not (both.kept & ~alone.kept).any()  # nothing the first hand refused is kept
    assert int(both.kept.sum()) == len(both.labels)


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


@pytest.mark.slow
def test_a_dataset_from_before_verify_also_resumes_and_one_verified_with_another_hand_does_not(tmp_path):
    root = tmp_path / "data"
    spec = dataset.DatasetSpec("train", 1, seed=6, max_objects=1, verify_probes=1)
    manifest = dataset.generate(spec, root, command="test")
    older = manifest | {"spec": {k: v for k, v in manifest["spec"].items() if k != "verify_also"}}
    (root / dataset.MANIFEST).write_text(json.dumps(older))
    assert len(dataset.generate(replace(spec, scenes=2), root, command="test")["failed_scenes"]) == 0
    (root / dataset.MANIFEST).write_text(json.dumps(older))  # a field it lacks reads as its default, not as asked
    for other in (replace(spec, scenes=3, verify_also=("parallel",)), replace(spec, scenes=3, verify_probes=2)):
        with pytest.raises(HarnessError, match="other settings"):
            dataset.generate(other, root)


@pytest.mark.slow
def test_label_precision_executes_with_the_hand_it_is_told(monkeypatch):
    from harness.learning import label_precision
    from harness.sim.execution import Executor

    hands: list[str] = []
    attempt = Executor.attempt

    def recording(self, *args, **kwargs):
        hands.append(self.gripper.name)
        return attempt(self, *args, **kwargs)

    monkeypatch.setattr(Executor, "attempt", recording)
    rows = label_precision.measure("train", scenes=2, per_scene=2, seed=1, execute_with="parallel")
    executed = int((rows["outcome"] != "not_convertible").sum())
    assert executed >= 1 and hands == ["parallel"] * executed


def test_a_dataset_spec_with_a_hand_there_is_not_or_without_rehearsals_is_refused():
    with pytest.raises(HarnessError, match="unknown gripper 'nope'"):
        dataset._check_spec(dataset.DatasetSpec("train", 1, verify_probes=1, verify_also=("nope",)))
    with pytest.raises(HarnessError, match="needs --verify"):
        dataset._check_spec(dataset.DatasetSpec("train", 1, verify_also=("parallel",)))
