"""The ground-truth candidates of the oracle and the ceiling's rehearsal loop, on synthetic views (no physics)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from harness.contract import CameraIntrinsics, GroundTruth, JawGeometry, Observation, PolicyError, Rehearsal
from policies.ceiling import CeilingPolicy
from policies.oracle import CandidateSpace, OraclePolicy, _chord, deep_first, ground_truth_candidates

FLOOR = 0.02
CAMERA_HEIGHT = 0.85
INTRINSICS = CameraIntrinsics()
POSE = np.diag([1.0, -1.0, -1.0, 1.0])
POSE[2, 3] = CAMERA_HEIGHT
JAWS = JawGeometry(d1=0.021, d2=0.083, jaw_thickness=0.02, max_opening=0.124, reach_below_tcp=0.0166,
                   palm_clearance=0.0433)


def _view(boxes: list[tuple[float, float, float, float, float]], target: int | None = None):
    """Boxes (x, y, half x, half y, top z) on the floor, seen from straight above: observation and truth."""
    v, u = np.mgrid[0:INTRINSICS.height, 0:INTRINSICS.width].astype(float)
    heights = np.full(u.shape, FLOOR)
    segmentation = np.full(u.shape, -1, np.int32)
    for index, (x, y, hx, hy, top) in enumerate(boxes):
        depth = CAMERA_HEIGHT - top
        inside = ((np.abs((u - INTRINSICS.cx) * depth / INTRINSICS.fx - x) <= hx)
                  & (np.abs(-(v - INTRINSICS.cy) * depth / INTRINSICS.fy - y) <= hy))
        heights[inside], segmentation[inside] = top, index
    depth_image = (CAMERA_HEIGHT - heights).astype(np.float32)
    observation = Observation(np.zeros((*u.shape, 3), np.uint8), depth_image, INTRINSICS, POSE, 0.0)
    centres = np.array([[x, y, (FLOOR + top) / 2] for x, y, _, _, top in boxes])
    truth = GroundTruth(tuple(f"box{i}" for i in range(len(boxes))), (), (), centres, FLOOR, target,
                        segmentation=segmentation, heights=heights)
    return observation, truth


def _best(boxes, target=None):
    observation, truth = _view(boxes, target)
    found = ground_truth_candidates(observation, JAWS, truth)
    return found, found.ranked()


def test_the_best_grasp_straddles_a_box_across_its_narrow_side_through_its_centre():
    found, order = _best([(0.0, 0.0, 0.02, 0.04, 0.05)])
    best = order[0]
    metres_per_px = (CAMERA_HEIGHT - 0.05) / INTRINSICS.fx
    assert abs(math.cos(found.theta[best])) > 0.99  # across x, the 4 cm side
    chord_px = 0.04 / metres_per_px
    assert chord_px + 2 < found.width_px[best] < chord_px + 2 * 0.004 / metres_per_px + 3
    assert math.hypot(found.u[best] - INTRINSICS.cx, found.v[best] - INTRINSICS.cy) < 3


def test_closing_along_a_long_objects_axis_costs_more_and_along_a_square_one_nothing():
    # A box three times longer (y) than wide (x) and a square one, far apart.
    boxes = [(-0.1, 0.0, 0.015, 0.045, 0.05), (0.1, 0.0, 0.03, 0.03, 0.05)]
    observation, truth = _view(boxes)
    plain = ground_truth_candidates(observation, JAWS, truth, CandidateSpace(along_weight=0.0))
    weighted = ground_truth_candidates(observation, JAWS, truth, CandidateSpace(along_weight=3.0))
    assert np.array_equal(plain.theta, weighted.theta)
    extra = weighted.cost - plain.cost
    along_y = np.abs(np.sin(plain.theta)) > 0.99
    across = np.abs(np.cos(plain.theta)) > 0.99
    assert np.allclose(extra[(plain.obj == 0) & along_y], 3.0, atol=0.05)
    assert np.allclose(extra[(plain.obj == 0) & across], 0.0, atol=0.05)
    assert np.allclose(extra[plain.obj == 1], 0.0)


def test_the_higher_object_comes_first_unless_a_target_is_named():
    boxes = [(-0.1, 0.0, 0.02, 0.03, 0.05), (0.1, 0.0, 0.02, 0.03, 0.08)]
    found, order = _best(boxes)
    assert found.obj[order[0]] == 1
    found, order = _best(boxes, target=0)
    assert set(found.obj.tolist()) == {0}


def test_the_wide_d2_jaw_goes_to_the_side_with_room():
    # A tall neighbour 3 cm to the right (+x, +u) of a box grasped across x: the narrow d1 jaw takes that side.
    found, order = _best([(0.0, 0.0, 0.02, 0.03, 0.05), (0.055, 0.0, 0.005, 0.06, 0.09)], target=0)
    across_x = [i for i in order if abs(math.cos(found.theta[i])) > 0.99]
    assert math.cos(found.theta[across_x[0]]) > 0.99  # the arrow (to the d1 jaw) points at the neighbour


def test_the_chord_is_the_run_through_the_point_widened_by_the_side_lines():
    occupied = np.zeros((1, 1, 3, 11), bool)
    occupied[0, 0, 0, 3:8] = True  # centre line: samples 3..7 around the centre sample 5
    occupied[0, 0, 0, 9] = True  # another run, not touching: ignored
    occupied[0, 0, 1, 2:6] = True  # a side line reaching one sample further left
    [(low, high)] = _chord(occupied, 5, lines=(3,))
    assert (low[0, 0], high[0, 0]) == (-3, 2)


def test_ties_are_broken_by_the_steps_generator():
    observation, truth = _view([(0.0, 0.0, 0.03, 0.03, 0.05)])
    oracle = OraclePolicy()
    firsts = set()
    for seed in range(6):
        oracle.reset(np.random.default_rng(seed))
        firsts.add(tuple(round(x, 3) for x in (lambda g: (g.u, g.v, g.theta, g.width_px))(
            oracle.plan(observation, JAWS, truth)[0])))
    oracle.reset(np.random.default_rng(0))
    again = oracle.plan(observation, JAWS, truth)[0]
    oracle.reset(np.random.default_rng(0))
    assert oracle.plan(observation, JAWS, truth)[0] == again
    assert len(firsts) > 1  # a square box: many near-equal grasps, not one repeated unchanged


def test_a_grasp_just_blocked_here_is_not_repeated_nor_one_like_it():
    from dataclasses import replace

    observation, truth = _view([(0.0, 0.0, 0.02, 0.04, 0.05)])
    oracle = OraclePolicy(score="geometric")
    oracle.reset(np.random.default_rng(0))
    first = oracle.plan(observation, JAWS, truth)[0]
    oracle.reset(np.random.default_rng(0))
    second = oracle.plan(observation, JAWS, replace(truth, blocked=(first,)))[0]
    turn = abs((second.theta - first.theta + math.pi) % (2 * math.pi) - math.pi)
    assert math.hypot(second.u - first.u, second.v - first.v) > 10 or turn > math.radians(25)
    # Blocked elsewhere (another spot, or the arrow the other way), the first choice stands.
    elsewhere = replace(first, u=first.u + 40)
    flipped = replace(first, theta=(first.theta + math.pi) % (2 * math.pi))
    for other in (elsewhere, flipped):
        oracle.reset(np.random.default_rng(0))
        assert oracle.plan(observation, JAWS, replace(truth, blocked=(other,)))[0] == first


def test_after_a_failure_the_other_objects_come_first_and_then_another_grasp_on_it():
    from dataclasses import replace

    from harness.contract import FailedGrasp

    observation, truth = _view([(-0.1, 0.0, 0.02, 0.03, 0.08), (0.1, 0.0, 0.02, 0.03, 0.05)])
    oracle = OraclePolicy(score="geometric")
    oracle.reset(np.random.default_rng(0))
    first = oracle.plan(observation, JAWS, truth)[0]
    x, y, z = (float(value) for value in truth.centres_of_mass[0])
    failed = FailedGrasp(first, "box0", "dropped", (x, y, z))
    oracle.reset(np.random.default_rng(0))
    assert oracle.plan(observation, JAWS, replace(truth, failed=(failed,)))[0].u > INTRINSICS.cx  # box1's side
    # With the box alone, another grasp on it than the one that failed.
    alone = replace(truth, target=0, failed=(failed,))
    oracle.reset(np.random.default_rng(0))
    second = oracle.plan(observation, JAWS, alone)[0]
    turn = abs((second.theta - first.theta + math.pi) % (2 * math.pi) - math.pi)
    assert math.hypot(second.u - first.u, second.v - first.v) > 10 or turn > math.radians(25)
    # Once the object has moved (it fell elsewhere, or was placed again), the failure says nothing of it.
    moved = FailedGrasp(first, "box0", "dropped", (x + 0.05, y, z))
    for memory in ((moved,), (replace(failed, object="gone"),)):
        oracle.reset(np.random.default_rng(0))
        assert oracle.plan(observation, JAWS, replace(truth, failed=memory))[0] == first


def test_a_failed_grasp_is_not_repeated_on_its_object_where_it_fell_back_turned():
    from dataclasses import replace

    from harness.contract import FailedGrasp, WorldGrasp, pixel_to_camera_point, transform_points
    from harness.trials.runner import in_object
    from policies.oracle import moved_grasp

    observation, truth = _view([(-0.1, 0.0, 0.02, 0.03, 0.05)], target=0)
    oracle = OraclePolicy(score="geometric")
    oracle.reset(np.random.default_rng(0))
    first = oracle.plan(observation, JAWS, truth)[0]
    depth = float(observation.depth[round(first.v), round(first.u)])
    point = transform_points(POSE, pixel_to_camera_point(first.u, first.v, depth, INTRINSICS))
    tried = WorldGrasp(point, first.theta, 0.06, point[2] - 0.01)  # this camera's image angles are world yaws
    failed = FailedGrasp(first, "box0", "dropped", tuple(truth.centres_of_mass[0]),
                         in_object(tried, truth.centres_of_mass[0], np.eye(3)))
    # The box fell back 8 cm away, turned a quarter about the vertical: the same grasp on it turns too.
    observation, truth = _view([(-0.1, 0.08, 0.03, 0.02, 0.05)], target=0)
    quarter = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    truth = replace(truth, rotations=quarter[None])
    same = moved_grasp(failed, truth, observation, 0)
    assert same is not None
    turned = (first.theta + math.pi / 2) % (2 * math.pi)
    assert abs((same.theta - turned + math.pi) % (2 * math.pi) - math.pi) < 1e-6
    oracle.reset(np.random.default_rng(0))
    again = oracle.plan(observation, JAWS, truth)[0]  # without the memory: the same grasp again

    def alike(grasp) -> bool:
        step = abs((grasp.theta - same.theta + math.pi) % (2 * math.pi) - math.pi)
        return math.hypot(grasp.u - same.u, grasp.v - same.v) <= 10 and step <= math.radians(25)

    assert alike(again)
    oracle.reset(np.random.default_rng(0))
    assert not alike(oracle.plan(observation, JAWS, replace(truth, failed=(failed,)))[0])
    # Turned over (the grasp's point now underneath), the failure says nothing of the grasps on top.
    over = np.diag([1.0, -1.0, -1.0])
    assert moved_grasp(failed, replace(truth, rotations=over[None]), observation, 0) is None
    oracle.reset(np.random.default_rng(0))
    assert oracle.plan(observation, JAWS, replace(truth, rotations=over[None], failed=(failed,)))[0] == again


class _Physics:
    """A fake harness: which candidates convert and how their rehearsals go."""

    def __init__(self, succeeds_from: int | None, refuse_every: int = 3, several_at: tuple[int, ...] = ()) -> None:
        """``several_at``: the rehearsals (0 first) that carry several objects, which the protocol counts."""
        self.succeeds_from, self.refuse_every, self.several_at = succeeds_from, refuse_every, several_at
        self.rehearsed: list[tuple[float, float, float, float]] = []

    def screen(self, candidates):
        return np.array([hash((c.u, c.v, c.theta)) % self.refuse_every != 0 for c in candidates])

    def rehearse(self, candidate) -> Rehearsal:
        self.rehearsed.append((candidate.u, candidate.v, candidate.theta, candidate.width_px))
        success = self.succeeds_from is not None and len(self.rehearsed) > self.succeeds_from
        if len(self.rehearsed) - 1 in self.several_at:
            return Rehearsal("multiple", False, counted=True)
        return Rehearsal("success" if success else "dropped", success, stopped_early=not success, counted=success)


def _ceiling_plan(physics: _Physics, rehearsals: int = 5):
    from dataclasses import replace

    observation, truth = _view([(0.0, 0.0, 0.02, 0.04, 0.05), (0.1, 0.05, 0.03, 0.02, 0.06)])
    truth = replace(truth, screen=physics.screen, rehearse=physics.rehearse)
    ceiling = CeilingPolicy(rehearsals=rehearsals)
    ceiling.reset(np.random.default_rng(0))
    return ceiling.plan(observation, JAWS, truth)


def test_the_ceiling_executes_the_first_grasp_that_succeeded_in_rehearsal():
    physics = _Physics(succeeds_from=2)
    plan = _ceiling_plan(physics)
    assert len(physics.rehearsed) == 3
    assert len(plan) == 1 and (plan[0].u, plan[0].v, plan[0].theta, plan[0].width_px) == physics.rehearsed[-1]


def test_the_ceiling_keeps_to_its_budget_skips_look_alikes_and_falls_back_on_its_best():
    physics = _Physics(succeeds_from=None)
    plan = _ceiling_plan(physics, rehearsals=4)
    assert len(physics.rehearsed) == 4 and len(plan) == 1
    assert (plan[0].u, plan[0].v, plan[0].theta, plan[0].width_px) == physics.rehearsed[0]
    for i, a in enumerate(physics.rehearsed):
        for b in physics.rehearsed[:i]:
            turn = abs((a[2] - b[2] + math.pi) % (2 * math.pi) - math.pi)
            assert not (math.hypot(a[0] - b[0], a[1] - b[1]) < 8 and turn < math.radians(20) and abs(a[3] - b[3]) < 8)


def test_where_nothing_succeeds_the_ceiling_executes_the_first_rehearsal_the_protocol_counts():
    physics = _Physics(succeeds_from=None, several_at=(2, 3))
    plan = _ceiling_plan(physics, rehearsals=5)
    assert len(physics.rehearsed) == 5  # a clean success is still looked for first
    assert (plan[0].u, plan[0].v, plan[0].theta, plan[0].width_px) == physics.rehearsed[2]
    physics = _Physics(succeeds_from=3, several_at=(1,))
    plan = _ceiling_plan(physics, rehearsals=5)
    assert len(physics.rehearsed) == 4 and (plan[0].u, plan[0].v) == physics.rehearsed[3][:2]


def test_the_ceiling_needs_the_harness_rehearsals():
    observation, truth = _view([(0.0, 0.0, 0.02, 0.04, 0.05)])
    with pytest.raises(PolicyError, match="rehearse"):
        CeilingPolicy().plan(observation, JAWS, truth)
    with pytest.raises(PolicyError, match="at least 1"):
        CeilingPolicy(rehearsals=0)


def test_with_the_harness_conversion_the_oracle_proposes_its_best_executable_grasp():
    from dataclasses import replace

    physics = _Physics(succeeds_from=None, refuse_every=2)
    observation, truth = _view([(0.0, 0.0, 0.02, 0.04, 0.05)])
    oracle = OraclePolicy(score="geometric")
    oracle.reset(np.random.default_rng(1))
    found, order = oracle.candidates(observation, JAWS, truth)
    oracle.reset(np.random.default_rng(1))
    plan = oracle.plan(observation, JAWS, replace(truth, screen=physics.screen))
    ranked = [found.grasp(int(i)) for i in order]
    first = next(g for g, ok in zip(ranked, physics.screen(ranked), strict=True) if ok)
    assert len(plan) == 1 and (plan[0].u, plan[0].v, plan[0].theta) == (first.u, first.v, first.theta)
    assert physics.rehearsed == []  # the oracle never rehearses


def test_the_success_score_reorders_the_first_executable_candidates_and_keeps_the_rest_in_cost_order():
    from dataclasses import replace

    physics = _Physics(succeeds_from=None, refuse_every=2)
    observation, truth = _view([(0.0, 0.0, 0.02, 0.04, 0.05), (0.1, 0.05, 0.03, 0.02, 0.06)])
    truth = replace(truth, screen=physics.screen)
    oracle = OraclePolicy(rerank=10, score_jitter=0.0)
    oracle.reset(np.random.default_rng(3))
    found, order = oracle.candidates(observation, JAWS, truth)
    assert oracle.score is not None
    screened = list(deep_first(oracle.converted(found, order, truth)))
    executable = list(oracle.executable(found, order, truth))
    assert sorted(executable) == sorted(screened) and executable[10:] == screened[10:]
    unknown = np.full(10, np.inf)  # the truth says nothing of how far each comes down: read as the average
    terms = {name: values[screened[:10]] for name, values in found.terms.items()}
    score = oracle.score({**terms, "descent_m": unknown})
    assert executable[:10] == [screened[i] for i in np.argsort(-score, kind="stable")]
    oracle.reset(np.random.default_rng(3))
    best = oracle.plan(observation, JAWS, truth)[0]
    assert (best.u, best.v, best.theta) == (found.u[executable[0]], found.v[executable[0]], found.theta[executable[0]])
    alone = replace(truth, target=1)  # one object named: the score, fitted to piles, stays out of it
    found, order = oracle.candidates(observation, JAWS, alone)
    assert list(oracle.executable(found, order, alone)) == list(deep_first(oracle.converted(found, order, alone)))


def test_candidates_whose_tcp_stays_above_their_point_are_tried_after_the_others():
    from dataclasses import replace

    from policies.oracle import SHALLOW_HELD

    physics = _Physics(succeeds_from=None, refuse_every=3)
    observation, truth = _view([(0.0, 0.0, 0.02, 0.04, 0.05), (0.1, 0.05, 0.03, 0.02, 0.06)])
    oracle = OraclePolicy(score="geometric")
    oracle.reset(np.random.default_rng(5))
    found, order = oracle.candidates(observation, JAWS, truth)
    in_order = list(deep_first(oracle.converted(found, order, replace(truth, screen=physics.screen))))

    def is_shallow(grasp) -> bool:  # a quarter of them would come down no lower than their point's surface
        return hash((grasp.u, grasp.v, grasp.theta, "shallow")) % 4 == 0

    def descent(grasps):
        return np.array([np.nan if not ok else (-0.004 if is_shallow(g) else 0.012)
                         for g, ok in zip(grasps, physics.screen(grasps), strict=True)])

    shallow = {i for i in in_order if is_shallow(found.grasp(i))}
    assert 0 < len(shallow) < len(in_order)

    told = replace(truth, screen=physics.screen, descent=descent)
    deferred = list(deep_first(oracle.converted(found, order, told)))
    expected: list[int] = []
    held: list[int] = []
    for position, index in enumerate(in_order):
        if index not in shallow:
            expected.append(index)
        elif len(held) < SHALLOW_HELD - 1:
            held.append(index)
        else:  # the last one held: those held, then everything in its order
            expected += [*held, index, *in_order[position + 1:]]
            break
    else:
        expected += held
    assert deferred == expected and deferred[0] not in shallow and sorted(deferred) == sorted(in_order)
    assert list(oracle.executable(found, order, told)) == deferred  # the geometric order: no score
    # Holding back is bounded: after SHALLOW_HELD shallow ones, the rest come in their order.
    many = [(i, 0.0) for i in range(SHALLOW_HELD + 3)] + [(100, 0.01)]
    assert list(deep_first(iter(many))) == [*range(SHALLOW_HELD + 3), 100]
    assert list(deep_first(iter([(1, 0.0), (2, 0.01), (3, math.inf)]))) == [2, 3, 1]


def test_the_score_reads_how_far_each_first_candidate_comes_down_and_the_rest_keep_shallow_ones_last():
    from dataclasses import replace

    physics = _Physics(succeeds_from=None, refuse_every=3)
    observation, truth = _view([(0.0, 0.0, 0.02, 0.04, 0.05), (0.1, 0.05, 0.03, 0.02, 0.06)])

    def descent(grasps):  # every third executable one stays at its point's surface
        return np.array([np.nan if not ok else (0.0 if int(g.u) % 3 == 0 else 0.012)
                         for g, ok in zip(grasps, physics.screen(grasps), strict=True)])

    told = replace(truth, screen=physics.screen, descent=descent)
    oracle = OraclePolicy(rerank=6, score_jitter=0.0, along_weight=0.0)  # the first six hold both descents
    oracle.reset(np.random.default_rng(2))
    found, order = oracle.candidates(observation, JAWS, told)
    assert oracle.score is not None and "descent_m" in oracle.score.features
    converted = list(oracle.converted(found, order, told))
    first = np.array([i for i, _ in converted[:6]])
    below = np.array([b for _, b in converted[:6]])
    assert 0.0 in below and 0.012 in below
    terms = {name: values[first] for name, values in found.terms.items()}
    score = oracle.score({**terms, "descent_m": below})
    assert not np.allclose(score, oracle.score({**terms, "descent_m": np.full(6, 0.012)}))
    executable = list(oracle.executable(found, order, told))
    assert executable[:6] == first[np.argsort(-score, kind="stable")].tolist()
    assert executable[6:] == list(deep_first(iter(converted[6:])))


def test_a_success_score_fits_a_rule_survives_its_file_and_refuses_other_terms(tmp_path):
    import json

    from policies.oracle_score import FEATURES, SuccessScore

    rng = np.random.default_rng(0)
    terms = {name: rng.normal(size=2000) for name in FEATURES}
    success = terms["offset_m"] < 0.3  # grasps near the centre of mass succeed
    model = SuccessScore.fit(terms, success, iterations=300)
    assert np.mean((model(terms) > 0) == success) > 0.95
    path = tmp_path / "score.json"
    path.write_text(json.dumps(model.to_json()))
    assert np.allclose(SuccessScore.load(path)(terms), model(terms))
    data = model.to_json()
    data["features"] = data["features"][:-1]
    path.write_text(json.dumps(data))
    with pytest.raises(PolicyError, match="terms"):
        OraclePolicy(score=str(path))
    with pytest.raises(PolicyError, match="cannot read"):
        OraclePolicy(score=str(tmp_path / "missing.json"))


def test_a_study_score_may_read_more_terms_than_the_oracle_but_the_oracle_refuses_it(tmp_path):
    import json

    from policies.oracle_score import FEATURES, SuccessScore

    rng = np.random.default_rng(1)
    terms = {name: rng.normal(size=1000) for name in (*FEATURES, "parallel")}
    success = terms["parallel"] > 0  # a rule only the extra term sees
    model = SuccessScore.fit(terms, success, iterations=300, features=(*FEATURES, "parallel"))
    assert np.mean((model(terms) > 0) == success) > 0.95
    assert model.to_json()["features"][-1] == "parallel"
    path = tmp_path / "study.json"
    path.write_text(json.dumps(model.to_json()))
    with pytest.raises(PolicyError, match="terms"):
        OraclePolicy(score=str(path))


def test_where_no_grasp_near_any_centre_of_mass_is_executable_the_oracle_and_ceiling_look_at_the_far_points():
    from dataclasses import replace

    observation, truth = _view([(0.0, 0.0, 0.10, 0.015, 0.04)])  # a 20 cm bar
    metres_per_px = (CAMERA_HEIGHT - 0.04) / INTRINSICS.fx

    def from_centre_m(grasp):
        return math.hypot(grasp.u - INTRINSICS.cx, grasp.v - INTRINSICS.cy) * metres_per_px

    def ends_only(candidates):  # a pile that leaves room only beside the bar's ends
        return np.array([from_centre_m(c) > 0.07 for c in candidates])

    oracle = OraclePolicy(score="geometric")
    oracle.reset(np.random.default_rng(0))
    near = oracle.plan(observation, JAWS, replace(truth, screen=lambda cs: np.ones(len(cs), bool)))[0]
    assert from_centre_m(near) < 0.05 + 0.005
    oracle.reset(np.random.default_rng(0))
    options = list(oracle.options(observation, JAWS, replace(truth, screen=lambda cs: np.ones(len(cs), bool))))
    assert len({id(found) for found, _ in options}) == 1  # every option from the first look: no second one
    oracle.reset(np.random.default_rng(0))
    far = oracle.plan(observation, JAWS, replace(truth, screen=ends_only))
    assert len(far) == 1 and from_centre_m(far[0]) > 0.07
    physics = _Physics(succeeds_from=0)
    ceiling = CeilingPolicy()
    ceiling.reset(np.random.default_rng(0))
    plan = ceiling.plan(observation, JAWS, replace(truth, screen=ends_only, rehearse=physics.rehearse))
    assert len(physics.rehearsed) == 1 and from_centre_m(plan[0]) > 0.07 and plan[0].confidence == 1.0
    oracle.reset(np.random.default_rng(0))
    assert oracle.plan(observation, JAWS, replace(truth, screen=lambda cs: np.zeros(len(cs), bool))) == []


def test_the_shipped_success_score_is_what_its_recorded_fit_gives_on_the_committed_study_lines():
    import sys
    from pathlib import Path

    from policies.oracle_score import FEATURES, SuccessScore

    root = Path(__file__).resolve().parents[1]
    shipped = SuccessScore.load()
    assert shipped.card["fit_command"].endswith(f"--out {shipped.card['data']} --fit --write "
                                                "policies/weights/oracle_score.json")
    sys.path.insert(0, str(root / "bench"))
    try:
        from oracle_study import study_lines
    finally:
        sys.path.remove(str(root / "bench"))
    lines = study_lines(root / shipped.card["data"])
    terms = {name: np.array([line[name] for line in lines], float) for name in FEATURES}
    refit = SuccessScore.fit(terms, np.array([line["success"] for line in lines], bool))
    # 1,500 Adam steps carry the last bits of OpenBLAS's kernels: fitted on a CPU with AVX-512, refitted on one
    # with AVX2 alone, the scores (spread 1.8) differ by at most 0.006 with harness.arithmetic's pins (which
    # conftest.py applies) and on another AVX-512 CPU by 0.058 without them; another seed moves them by 3.9 and
    # 100 fewer steps by 0.5.
    assert np.allclose(refit(terms), shipped(terms), rtol=0, atol=0.05)
