"""What the harness hands a privileged policy: the scene's truth, its own conversion, and rehearsals.

A rehearsal runs a candidate's whole attempt (the same conversion, target and judgement as the
real attempt) from the step's starting physics state, then puts that state back. Every rehearsal
and the real attempt after them start from the same saved state, restored into a freshly reset
``MjData`` (:meth:`harness.sim.scene.Scene.restore_state`), so MuJoCo, which is deterministic on one
thread, plays a rehearsed grasp exactly as the real one will play: what succeeded in rehearsal
succeeds when executed.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from harness.contract import FailedGrasp, GroundTruth, ImageGrasp, Observation, Rehearsal, surface_heights
from harness.sim.execution import Executor, Outcome
from harness.trials.conversion import Conversion


def planned_target(segmentation: np.ndarray, u: float, v: float, radius: int = 2) -> int | None:
    """The object under an image grasp point: the segmentation at the pixel, else the most common
    object within ``radius`` pixels (a grasp point on an object's very edge), else None."""
    height, width = segmentation.shape
    iu, iv = int(np.rint(u)), int(np.rint(v))
    if not (0 <= iu < width and 0 <= iv < height):
        return None
    if segmentation[iv, iu] >= 0:
        return int(segmentation[iv, iu])
    window = segmentation[max(0, iv - radius):iv + radius + 1, max(0, iu - radius):iu + radius + 1]
    objects = window[window >= 0]
    return int(np.bincount(objects).argmax()) if objects.size else None


class Rehearsals:
    """Rehearses candidates of one step; counts them. Construct it before the step's real attempt: it
    saves the starting state, the first rehearsal restores it into a fresh ``MjData`` before it runs and
    every rehearsal after, so a real attempt that follows rehearsals starts as each of them did. A step
    that rehearses nothing (the oracle's) restores nothing."""

    def __init__(self, executor: Executor, convert: Callable[[ImageGrasp], Conversion], segmentation: np.ndarray,
                 require_target: bool, multiple_counts: bool = False) -> None:
        """``require_target`` and ``multiple_counts`` are the protocol's rules: success is the target's, and
        several objects in one grasp count (:attr:`Rehearsal.counted`)."""
        self.executor, self.convert, self.segmentation = executor, convert, segmentation
        self.require_target, self.multiple_counts = require_target, multiple_counts
        self.scene = executor.scene
        self.start = self.scene.save_state()
        self._from_start = False
        """Whether the scene runs from the saved state restored (the first rehearsal restores it)."""
        self.outcomes: list[str] = []
        """The outcome of each rehearsal run (refused candidates are not rehearsed and not counted)."""
        self.sim_seconds = 0.0

    @property
    def count(self) -> int:
        return len(self.outcomes)

    def summary(self) -> str:
        """E.g. ``rehearsed 12: blocked 8, dropped 4`` (empty if none ran)."""
        if not self.outcomes:
            return ""
        counts = Counter(self.outcomes)
        return f"rehearsed {self.count}: " + ", ".join(f"{name} {n}" for name, n in counts.most_common())

    def __call__(self, candidate: ImageGrasp, stop_early: bool = True) -> Rehearsal:
        """``stop_early``: end at the first sign of failure (a whole rehearsal gives the outcome the real
        attempt would have, failures included, at the cost of a whole attempt)."""
        conversion = self.convert(candidate)
        if conversion.grasp is None:
            return Rehearsal("refused", False, detail=conversion.reason)
        target = planned_target(self.segmentation, candidate.u, candidate.v)
        if not self._from_start:
            self.scene.restore_state(self.start)
            self._from_start = True
        on_tick, self.executor.on_tick = self.executor.on_tick, None  # a video shows the real attempt only
        try:
            record = self.executor.attempt(conversion.grasp, target=target, require_target=self.require_target,
                                           stop_early=stop_early)
        finally:
            self.executor.on_tick = on_tick
            self.scene.restore_state(self.start)
        self.outcomes.append(record.outcome.value)
        self.sim_seconds += record.sim_seconds
        success = record.outcome == Outcome.SUCCESS
        return Rehearsal(record.outcome.value, success, bool(record.stopped_early), record.detail, record.sim_seconds,
                         counted=success or (record.outcome == Outcome.MULTIPLE and self.multiple_counts))


def descent_for(convert: Callable[[ImageGrasp], Conversion],
                eq11: Callable[[Sequence[ImageGrasp]], np.ndarray]) -> Callable[[Sequence[ImageGrasp]], np.ndarray]:
    """The conversion as a privileged policy may ask it (:attr:`GroundTruth.descent`): how far below its
    grasp point's surface each candidate's TCP comes down, NaN where it would not be executed."""
    def descent(candidates: Sequence[ImageGrasp]) -> np.ndarray:
        candidates = list(candidates)
        below = np.full(len(candidates), np.nan)
        for k in np.flatnonzero(eq11(candidates)).tolist():
            grasp = convert(candidates[k]).grasp
            if grasp is not None:
                below[k] = grasp.point[2] - grasp.depth
        return below
    return descent


def privileged_truth(executor: Executor, clean_depth: np.ndarray, observation: Observation, target: int | None,
                     segmentation: np.ndarray, descent: Callable[[Sequence[ImageGrasp]], np.ndarray],
                     rehearsals: Rehearsals, blocked: Sequence[ImageGrasp] = (),
                     failed: Sequence[FailedGrasp] = ()) -> GroundTruth:
    """The scene's ground truth with the view's segmentation and noise-free heights (from
    ``clean_depth``, the observation's render before its noise), indexed as the truth's objects are;
    the conversion (``descent``, :func:`descent_for`, and the screen it gives), rehearsals, the grasps
    just blocked here and the set's latest failures."""
    scene = executor.scene
    truth = scene.ground_truth(target)
    listed = sorted(scene.active)
    lookup = np.full(len(scene.objects) + 1, -1, np.int32)  # the last entry maps -1 (no object) to -1
    lookup[listed] = np.arange(len(listed))
    clean = observation if clean_depth is observation.depth else replace(observation, depth=clean_depth)
    return replace(truth, segmentation=lookup[segmentation], heights=surface_heights(clean),
                   screen=lambda candidates: np.isfinite(descent(candidates)), descent=descent,
                   rehearse=rehearsals, blocked=tuple(blocked), failed=tuple(failed))
