"""A protocol: every rule of a paper's trials as a field whose default is the paper's value.

:mod:`harness.trials.protocols` reads and validates the files; :mod:`harness.trials.rules` plays
them out.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from harness.contract import HarnessError


class ProtocolError(HarnessError):
    """A protocol file or override that breaks the rules of the format."""


@dataclass(frozen=True)
class Protocol:
    name: str
    kind: str = "quota"
    """Picks the rules class (:func:`harness.trials.rules.rules_for`). ``quota``: paper A, grasp each
    object ``successes_per_object`` times; ``attempts``: paper B, ``attempts_per_object`` single-object
    trials each; ``clear``: VGN / GIGA clear-the-bin rounds."""
    description: str = ""
    groups: tuple[str, ...] = ("known",)
    """Object sets that make the protocol's cells (a run may pick one with --objects)."""
    objects_per_scene: int = 1
    """M: objects in the workspace at once."""
    objects_used: int = 0
    """How many objects of the group a set uses, chosen by its seed (0: all of them)."""
    successes_per_object: int = 10
    attempts_per_object: int = 10
    max_consecutive_failures: int = 5
    """Paper A: five failures in a row and the objects are placed again; clear-the-bin: 2 end a round."""
    confidence_threshold: float = 0.5
    jaw_clearance_m: float = 0.005
    policy_timeout_s: float = 60.0
    """A policy still planning after this long is stopped and the step recorded as a policy error
    (0: no limit)."""
    max_attempts: int = 600
    """Hard cap on attempts per set: a policy that never succeeds still terminates."""
    max_attempts_per_object: int = 40
    """Quota protocols: an object tried this often without reaching its quota is retired and reported
    short of quota, so one ungraspable object cannot use up the set's attempts."""
    multiple_counts_as_success: bool = True
    """Paper A: several objects in one grasp -> one, at random, of those that reached the receptacle is
    credited; the rest go back."""
    require_target: bool = True
    """Paper A: success is the grasp transporting *the target* (the object under the grasp point) to
    the receptacle; another object transported is a ``wrong_object`` failure. Clear-the-bin counts
    any object removed, so its protocols turn this off."""
    shallow_grasps_last: bool = False
    """Paper A executes the first candidate that converts (eq. 11). The harness steps the hand down to 3 cm
    below the grasp point while nothing is in the way, and a grasp whose descent something stops within
    one step of the surface pinches only the object's top; true executes such a candidate of an
    unprivileged policy only where no candidate ranked after it goes deeper
    (:func:`harness.trials.trial.select_grasp`). It helped AFFGA-Net's parallel jaw and cost the triangle
    network on Table V, so it is not the default."""
    depth_noise: bool = True
    """The policy and the grasp conversion see depth with a D435i's stereo error
    (:class:`harness.sim.camera.DepthNoise`); false gives them perfect depth."""
    rounds: int = 20
    """Clear-the-bin: rounds per set."""
    placement: str = "pile"
    """Clear-the-bin: ``pile`` (dropped) or ``packed`` (set down upright)."""
    paper_reference: dict[str, Any] = field(default_factory=dict)
    source: Path | None = None
    text: str = ""

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.text.encode()).hexdigest()
