"""The ceiling: the oracle's candidates, each rehearsed in physics before one is executed.

It ranks the oracle's candidates the same way, keeps those the harness's conversion would execute
(:attr:`GroundTruth.screen`), and rehearses them in turn (:attr:`GroundTruth.rehearse`, a copy of
the step's physics state) until one succeeds or ``rehearsals`` have been run; that one is executed,
else the first whose rehearsal the protocol counts all the same (several objects in one grasp, paper
A), else the best ranked. A candidate that lands within a centimetre of a failed one, across the same
direction, is skipped: it would fail the same way. What the ceiling cannot grasp, no top-down
policy of this hand can be expected to grasp here: every table can show it beside the others.
"""

from __future__ import annotations

import math

from harness.contract import GroundTruth, ImageGrasp, JawGeometry, Observation, PolicyError
from policies.oracle import Candidates, OraclePolicy, turn


class CeilingPolicy(OraclePolicy):
    name = "ceiling"
    inputs = "ground truth and rehearsals in physics"

    def __init__(self, rehearsals: int = 12, **oracle_options) -> None:
        """``oracle_options``: any of :class:`OraclePolicy`'s, which ranks the candidates it rehearses."""
        super().__init__(**oracle_options)
        self.rehearsals = int(rehearsals)
        if self.rehearsals < 1:
            raise PolicyError(f"rehearsals must be at least 1, got {rehearsals}")

    def plan(self, observation: Observation, jaws: JawGeometry,
             ground_truth: GroundTruth | None = None) -> list[ImageGrasp]:
        if ground_truth is None or ground_truth.screen is None or ground_truth.rehearse is None:
            raise PolicyError("the ceiling rehearses its grasps: the harness must pass screen and rehearse "
                              "with the ground truth")
        failed: list[tuple[Candidates, int]] = []
        best: tuple[Candidates, int] | None = None
        counted: tuple[Candidates, int] | None = None
        for option in self.options(observation, jaws, ground_truth):
            if best is None:
                best = option
            if any(_alike(option, other) for other in failed):
                continue
            found, index = option
            rehearsal = ground_truth.rehearse(found.grasp(index))
            if rehearsal.success:
                return [found.grasp(index, 1.0)]
            if rehearsal.counted and counted is None:
                counted = option
            failed.append(option)
            if len(failed) >= self.rehearsals:
                break
        chosen = counted or best
        return [chosen[0].grasp(chosen[1], 0.9)] if chosen is not None else []


def _alike(a: tuple[Candidates, int], b: tuple[Candidates, int]) -> bool:
    """Same object, grasp points within a centimetre's worth of pixels (8 px), arrows within 20 degrees."""
    (found_a, i), (found_b, j) = a, b
    return bool(found_a.obj[i] == found_b.obj[j]
                and math.hypot(found_a.u[i] - found_b.u[j], found_a.v[i] - found_b.v[j]) < 8
                and turn(found_a.theta[i], found_b.theta[j]) < math.radians(20)
                and abs(found_a.width_px[i] - found_b.width_px[j]) < 8)
