"""Labels that physics has confirmed: a labelled object's grasps are rehearsed before they are kept.

The geometric labeller (:mod:`harness.learning.labelling`) is right about 89 % of the time: a grasp
that converts can still slip off a sphere, tilt a long part out of the hand or be blocked by a
neighbour the depth image hid. Here, for every labelled object, a few of its labelled grasps
(``probes``, spread along the labelled region) are run as whole attempts in a copy of the scene's
physics (the ceiling's rehearsal, :class:`harness.trials.rehearsal.Rehearsals`). Each labelled
pixel follows the probe nearest to it: it is kept where that probe succeeded and dropped where it
failed. AGA labels have no separate negative class, so a dropped pixel is a negative: the region
head learns "no grasp here" on it, as on every unlabelled pixel.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from harness.contract import HarnessError, ImageGrasp, JawGeometry, Observation, surface_heights
from harness.learning.labelling import GraspLabels
from harness.sim.grippers import make_gripper
from harness.sim.world import World, twin_world
from harness.trials.conversion import Conversion, ConversionSettings, image_to_world
from harness.trials.rehearsal import Rehearsals


@dataclass
class Verification:
    """What the rehearsals of one scene found."""

    labels: GraspLabels
    """The labels whose nearest probe succeeded."""
    kept: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    """Per row of the unverified labels: kept."""
    probes: list[int] = field(default_factory=list)
    """Rows of the unverified labels that were rehearsed (held-out checks draw from the others)."""
    outcomes: Counter = field(default_factory=Counter)
    dropped_objects: int = 0
    """Labelled objects none of whose probes succeeded."""


def probe_rows(labels: GraspLabels, rows: np.ndarray, probes: int) -> np.ndarray:
    """``probes`` of ``rows`` (one object's labels) spread along the region's long axis, at the
    quantiles 1/2p, 3/2p, ... of the pixels' positions on it."""
    points = np.stack([labels.cols[rows], labels.rows[rows]], axis=1).astype(float)
    centred = points - points.mean(axis=0)
    if len(rows) > 1 and np.ptp(centred, axis=0).any():
        axis = np.linalg.svd(centred, full_matrices=False)[2][0]
        axis = axis if axis[np.argmax(np.abs(axis))] > 0 else -axis  # the same probes whatever the rows' order
    else:
        axis = np.array([1.0, 0.0])
    order = np.argsort(centred @ axis, kind="stable")
    picks = ((np.arange(probes) + 0.5) / probes * len(rows)).astype(int)
    return rows[order[np.unique(np.minimum(picks, len(rows) - 1))]]


def check_hands(probes: int, also: tuple[str, ...]) -> None:
    """Refuse, before any scene is built, further hands without rehearsals or a hand there is not."""
    if also and not probes:
        raise HarnessError("--verify-also needs --verify: it names further hands the verifying rehearsals run with")
    for hand in also:
        make_gripper(hand)  # an unknown name is refused with the hands there are


def verify_labels(labels: GraspLabels, observation: Observation, segmentation: np.ndarray, world: World,
                  jaws: JawGeometry, floor_z: float, probes: int, also: tuple[str, ...] = (),
                  conversion: ConversionSettings = ConversionSettings()) -> Verification:
    """Rehearse ``probes`` labelled grasps per object (a success needs its own object in the
    receptacle) and keep each labelled pixel whose nearest probe succeeded. ``also`` names further
    hands: a probe that succeeded with ``world``'s hand is rehearsed with each of them too, in a twin
    of the scene (:func:`harness.sim.world.twin_world`), and counts as a success only if it succeeds
    with every one, so that the labels hold for every hand a network trained on them is run with.
    The scene's physics state is unchanged afterwards."""
    heights = surface_heights(observation)
    twins = [twin_world(world, hand) for hand in also]
    try:
        rehearsers = []
        for name, each in [("", world), *zip(also, twins, strict=True)]:
            assert each.executor is not None and each.gripper is not None  # a world built with a hand has both
            convert = _converter(observation, jaws if each is world else each.gripper.jaws(), floor_z, conversion,
                                 heights)
            rehearsers.append((name, Rehearsals(each.executor, convert, segmentation, require_target=True)))
        return _verify(labels, probes, rehearsers)
    finally:
        for twin in twins:
            twin.close()


def _converter(observation: Observation, jaws: JawGeometry, floor_z: float, settings: ConversionSettings,
               heights: np.ndarray) -> Callable[[ImageGrasp], Conversion]:
    """The image-to-world conversion for one hand's jaws."""
    return lambda grasp: image_to_world(grasp, observation, jaws, floor_z, settings, heights)


def _verify(labels: GraspLabels, probes: int, rehearsers: list[tuple[str, Rehearsals]]) -> Verification:
    keep = np.zeros(len(labels), bool)
    result = Verification(labels)
    for obj in np.unique(labels.object_index):
        rows = np.nonzero(labels.object_index == obj)[0]
        picked = probe_rows(labels, rows, probes)
        succeeded = []
        for row in picked:
            grasp = ImageGrasp(float(labels.cols[row]), float(labels.rows[row]), float(labels.theta[row]),
                               float(labels.width_px[row]))
            success = True
            for name, rehearse in rehearsers:
                rehearsal = rehearse(grasp)
                result.outcomes[f"{name}: {rehearsal.outcome}" if name else rehearsal.outcome] += 1
                success = rehearsal.success
                if not success:
                    break
            succeeded.append(success)
        result.probes.extend(int(r) for r in picked)
        result.dropped_objects += not any(succeeded)
        pixels = np.stack([labels.cols[rows], labels.rows[rows]], axis=1).astype(float)
        centres = np.stack([labels.cols[picked], labels.rows[picked]], axis=1).astype(float)
        nearest = np.argmin(((pixels[:, None] - centres[None]) ** 2).sum(axis=2), axis=1)
        keep[rows] = np.array(succeeded)[nearest]
    result.labels, result.kept = labels.select(keep), keep
    return result
