"""The policy interface: an observation in, ranked image-plane grasp candidates out.

Everything a harness reads of a policy is declared here, so nothing is looked up by name: what
it needs (``inputs``, ``needs_ground_truth``), which gripper its grasps are meant for
(``plans_for``), where its weights came from (:meth:`provenance`) and its random generator
(:meth:`reset`).
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np

from harness.contract.grasps import ImageGrasp, JawGeometry
from harness.contract.observation import GroundTruth, Observation


@dataclass(frozen=True)
class Provenance:
    """Where a policy's behaviour comes from, for a run's manifest."""

    weights: str | None = None
    """Path of the weights in use (learned policies)."""
    weights_sha256: str = ""
    precision: str = ""
    """Inference precision (``fp32``, ``bf16``), where the policy chooses one."""
    trained_on: str | None = None
    """The object set the weights' training data was drawn from (their card says)."""
    settings: dict[str, float | str] = field(default_factory=dict)
    """What else shapes its grasps, whether passed as an option or read from the weights' card
    (e.g. ``widen``)."""


class Policy(abc.ABC):
    """A grasp policy. It never touches the simulator: the harness converts and executes.

    ``needs_ground_truth`` is True only for privileged policies (oracles); the harness then passes
    the scene's :class:`GroundTruth`, which no other policy receives, and marks every table.
    """

    name: ClassVar[str]
    needs_ground_truth: ClassVar[bool] = False
    representation: ClassVar[str] = "image grasp"
    """The grasp representation the policy predicts in, for listings."""
    inputs: ClassVar[str] = "rgb-d"
    """What of the observation it uses, for listings; the harness renders colour only for ``rgb``."""
    plans_for: ClassVar[str | None] = None
    """The gripper whose grasps it plans (e.g. ``parallel`` for GG-CNN); None: any."""

    rng: np.random.Generator = np.random.default_rng(0)

    def reset(self, rng: np.random.Generator) -> None:
        """Take the random generator for the coming step. The harness derives it from the set's seed
        and the step, so a resumed run draws the same numbers without checkpointing the policy."""
        self.rng = rng

    @classmethod
    def default_weights(cls) -> Path | None:
        """The weights file a learned policy loads when it is given none (None: it has no weights)."""
        return None

    def provenance(self) -> Provenance:
        """What the manifest records of the policy (nothing, for a policy without weights)."""
        return Provenance()

    def defers_shallow_grasps(self, jaws: JawGeometry) -> int:
        """How many depth steps (3 mm each) below the grasp point's surface make a grasp shallow; 0 (or
        False): none, True counts as 1. The harness executes a grasp of this policy whose descent
        something other than the floor stops within that many steps of the grasp point's surface (the
        pads would pinch only what lies above) only where no later candidate comes down deeper; 10 (the
        whole descent) defers every grasp stopped short. Whether that helps depends on the policy and
        the hand."""
        return 0

    @abc.abstractmethod
    def plan(self, observation: Observation, jaws: JawGeometry,
             ground_truth: GroundTruth | None = None) -> list[ImageGrasp]:
        """Grasp candidates, best first, each with a confidence in [0, 1]."""

    def plan_again(self, observation: Observation, jaws: JawGeometry) -> list[ImageGrasp]:
        """More candidates for the same ``observation``, asked once in a step and only when none of
        :meth:`plan`'s could be executed: grasps too many to propose at every step (default: none). The
        step abstains only when none of these can be executed either."""
        return []
