"""Seed streams: training scenes keep their legacy stream, and no other purpose can replay one."""

from __future__ import annotations

import numpy as np
import pytest

from harness import seeding

SEEDS = range(51)
INDICES = range(51)


def _first_draws(rng: np.random.Generator) -> tuple[int, ...]:
    return tuple(int(x) for x in rng.integers(0, 2**63, size=4))


def test_training_scenes_keep_the_stream_the_shipped_data_was_made_with():
    for seed, index in [(0, 0), (3, 7), (12345, 50)]:
        legacy = np.random.default_rng([seed, index])
        assert _first_draws(seeding.stream(seeding.TRAINING, seed, index)) == _first_draws(legacy)


def test_old_default_seeding_replayed_training_scene_zero():
    """Why the purposes are tagged: an untagged default_rng(S) is training scene (S, 0)."""
    for seed in (0, 1, 42):
        assert _first_draws(np.random.default_rng(seed)) == _first_draws(seeding.stream(seeding.TRAINING, seed, 0))


TRAINING_STARTS = {_first_draws(seeding.stream(seeding.TRAINING, s, k)) for s in SEEDS for k in INDICES}


@pytest.mark.parametrize("purpose", [seeding.EVALUATION, seeding.SCENE])
def test_tagged_streams_never_start_like_a_training_scene(purpose):
    assert len(TRAINING_STARTS) == len(SEEDS) * len(INDICES)
    tagged = {_first_draws(seeding.stream(purpose, s)) for s in SEEDS}
    assert len(tagged) == len(SEEDS)
    assert not tagged & TRAINING_STARTS


def test_depth_noise_never_starts_like_a_training_scene():
    noise = {_first_draws(seeding.stream(seeding.DEPTH_NOISE, s, k)) for s in SEEDS for k in INDICES}
    assert len(noise) == len(SEEDS) * len(INDICES)
    assert not noise & TRAINING_STARTS


def test_evaluation_and_scene_streams_differ():
    evaluation = {_first_draws(seeding.stream(seeding.EVALUATION, s)) for s in SEEDS}
    scene = {_first_draws(seeding.stream(seeding.SCENE, s)) for s in SEEDS}
    assert not evaluation & scene


def test_streams_are_deterministic():
    for purpose, keys in [(seeding.EVALUATION, (7,)), (seeding.SCENE, (7,)), (seeding.TRAINING, (7, 3))]:
        a, b = seeding.stream(purpose, *keys), seeding.stream(purpose, *keys)
        np.testing.assert_array_equal(a.random(16), b.random(16))
        assert a.bit_generator.state == b.bit_generator.state


def test_bad_purpose_or_keys_are_refused():
    with pytest.raises(ValueError, match="unknown seed purpose 'nope'"):
        seeding.stream("nope", 0)
    with pytest.raises(ValueError, match="non-negative"):
        seeding.stream(seeding.EVALUATION, -1)
    with pytest.raises(ValueError, match="at least one key"):
        seeding.stream(seeding.EVALUATION)
