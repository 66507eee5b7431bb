"""Seed streams: one random generator per purpose and keys, so that purposes never share a stream.

A stream is a ``numpy.random.Generator`` on ``SeedSequence(entropy=keys, spawn_key=(tag,))``, the
purpose's tag being the spawn key. numpy pads the entropy to its pool size before it mixes the spawn
key in, so ``default_rng(0)`` (entropy ``[0]``) and ``default_rng([0, 0])`` are the same stream while a
tagged stream is not: two purposes differ in what they feed ``SeedSequence`` whatever seeds the user
picks, not merely in their default seeds.

Training scenes are the one untagged purpose: they keep the entropy ``[seed, index]`` that generated
the data of the shipped weights (``policies/weights/*.card.json`` record the command), so that command
still reproduces those scenes byte for byte. Every other purpose is tagged, and so cannot replay a
training scene by accident.
"""

from __future__ import annotations

import numpy as np

TRAINING = "training"
"""Dataset scenes (``harness/learning/dataset.py``) and the label-precision check that rebuilds them:
keys ``(seed, index)``."""
EVALUATION = "evaluation"
"""A protocol set of the runner (``harness/trials/runner.py``): key ``(seed,)``."""
SCENE = "scene"
"""The ``scene`` command's one-off scene for a look at the setup (``harness/sim/scene.py``): key ``(seed,)``."""

POLICY = "policy"
"""A policy's random generator in one step of a set (``Policy.reset``): keys ``(seed, step)``."""
DEPTH_NOISE = "depth-noise"
"""The depth camera's noise in one step of a set (``harness/trials/runner.py``): keys ``(seed, step)``."""

_TAGS: dict[str, int | None] = {TRAINING: None, EVALUATION: 1, SCENE: 2, DEPTH_NOISE: 3, POLICY: 4}
"""Spawn-key tag per purpose; ``None`` is the legacy untagged training entropy. Never reuse a tag."""


def seed_sequence(purpose: str, *keys: int) -> np.random.SeedSequence:
    """The seed sequence of a purpose and its keys (non-negative integers, e.g. seed and scene index)."""
    if purpose not in _TAGS:
        raise ValueError(f"unknown seed purpose {purpose!r}; available: {', '.join(sorted(_TAGS))}")
    if not keys:
        raise ValueError(f"a {purpose} stream needs at least one key (its seed)")
    entropy = [int(key) for key in keys]
    if any(key < 0 for key in entropy):
        raise ValueError(f"seed keys must be non-negative integers, got {entropy}")
    tag = _TAGS[purpose]
    if tag is None:
        return np.random.SeedSequence(entropy)
    return np.random.SeedSequence(entropy, spawn_key=(tag,))


def stream(purpose: str, *keys: int) -> np.random.Generator:
    """A fresh generator for a purpose; the same purpose and keys always give the same draws."""
    return np.random.Generator(np.random.PCG64(seed_sequence(purpose, *keys)))
