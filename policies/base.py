"""The policy interface: an observation in, ranked image-plane grasp candidates out."""

from __future__ import annotations

import abc
from typing import ClassVar

from harness.grasps import ImageGrasp, JawGeometry
from harness.observation import GroundTruth, Observation


class Policy(abc.ABC):
    """A grasp policy. It never touches the simulator: the harness converts and executes.

    ``needs_ground_truth`` is True only for oracles; the harness then passes the scene's
    :class:`GroundTruth`, which no learned or image-only policy receives.
    """

    name: ClassVar[str]
    needs_ground_truth: ClassVar[bool] = False
    representation: ClassVar[str] = "image grasp"
    """The grasp representation the policy predicts in, for listings."""
    inputs: ClassVar[str] = "rgb-d"
    """What of the observation it uses, for listings."""
    weights: str | None = None
    """Path of the weights in use (learned policies), recorded in a run's manifest."""

    @abc.abstractmethod
    def plan(self, observation: Observation, jaws: JawGeometry, ground_truth: GroundTruth | None = None) -> list[ImageGrasp]:
        """Grasp candidates, best first, each with a confidence in [0, 1]."""
