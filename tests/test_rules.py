"""The protocol rules on their own: fake attempts on a fake bin, no physics."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from harness.contract import HarnessError
from harness.trials.protocol import Protocol
from harness.trials.rules import RULES, AttemptsRules, ClearRules, Counters, QuotaRules, Rules, rules_for

NAMES = ["a", "b", "c"]


class FakeBin:
    """A workspace that only keeps sets: what is in play, in the receptacle, out of the bin."""

    def __init__(self, crowded: set[int] | None = None) -> None:
        self._active: set[int] = set()
        self.receptacle: set[int] = set()
        self.outside: set[int] = set()
        self.crowded = crowded or set()
        self.log: list[tuple[str, list[int]]] = []

    @property
    def active(self) -> set[int]:
        return self._active

    def in_bin(self, index: int) -> bool:
        return index not in self.outside and index not in self.receptacle

    def in_receptacle(self, index: int) -> bool:
        return index in self.receptacle

    def remove(self, index: int) -> None:
        self._active.discard(index)
        self.receptacle.discard(index)
        self.outside.discard(index)

    def drop(self, indices: list[int]) -> None:
        self.log.append(("drop", list(indices)))
        self._active |= set(indices)
        self.receptacle -= set(indices)
        self.outside -= set(indices)

    def place_upright(self, indices: list[int]) -> list[str]:
        self.log.append(("upright", list(indices)))
        self._active |= set(indices)
        crowded = sorted(self.crowded & set(indices))
        return [f"no free upright spot for {crowded}: dropped in instead"] if crowded else []

    def rebuild(self) -> None:
        self.log.append(("rebuild", sorted(self._active)))


def _result(outcome: str, transported: tuple[str, ...] = (), target: str | None = None):
    attempt = SimpleNamespace(transported=list(transported), target=target)
    return SimpleNamespace(outcome=outcome, attempt=None if outcome in ("no_grasp", "policy_error") else attempt)


def _rules(kind: str, names: list[str] = NAMES, seed: int = 0, **fields) -> Rules:
    protocol = Protocol(name=kind, kind=kind, **fields)
    return rules_for(protocol)(protocol, names, np.random.default_rng(seed))


def _succeed(rules: Rules, world: FakeBin, index: int):
    """The grasp took object ``index`` to the receptacle."""
    rules.begin(world)
    world.receptacle.add(index)
    return rules.settle(_result("success", (rules.names[index],), rules.names[index]), world)


def _fail(rules: Rules, world: FakeBin, outcome: str = "no_grasp"):
    target = rules.begin(world)
    name = rules.names[target] if target is not None else None
    return rules.settle(_result(outcome, (), name), world)


def test_the_registry_holds_one_rules_class_per_kind_in_the_documented_order():
    assert list(RULES) == ["quota", "attempts", "clear"]
    assert [RULES[kind] for kind in RULES] == [QuotaRules, AttemptsRules, ClearRules]
    with pytest.raises(HarnessError, match="no rules for kind 'forever'"):
        rules_for(Protocol(name="x", kind="forever"))


def test_the_outcome_strings_are_the_simulators():
    from harness.sim.execution import Outcome
    from harness.trials import rules, trial

    assert (rules.SUCCESS, rules.MULTIPLE, rules.INVALID) == (Outcome.SUCCESS, Outcome.MULTIPLE, Outcome.INVALID)
    assert rules.NO_GRASP == trial.NO_GRASP


def test_quota_credits_places_back_below_quota_and_retires_at_quota():
    rules, world = _rules("quota", objects_per_scene=2, successes_per_object=2), FakeBin()
    rules.start(world)
    first, waiting = sorted(world.active), list(rules.state.queue)
    assert len(first) == 2 and len(waiting) == 1
    index = first[0]
    verdict = _succeed(rules, world, index)
    assert verdict.credited == NAMES[index] and verdict.replaced == [NAMES[index]] and verdict.retired == []
    assert rules.state.successes[NAMES[index]] == 1 and index in world.active
    verdict = _succeed(rules, world, index)
    assert verdict.credited == NAMES[index] and verdict.replaced == [] and verdict.retired == [NAMES[index]]
    assert index not in world.active and waiting[0] in world.active  # the next object came in
    assert rules.state.queue == [] and not rules.done


def test_quota_places_everything_again_after_five_failures_in_a_row():
    rules, world = _rules("quota", objects_per_scene=3), FakeBin()
    rules.start(world)
    verdicts = [_fail(rules, world) for _ in range(6)]
    assert [v.consecutive for v in verdicts] == [0, 1, 2, 3, 4, 0]
    assert [bool(v.replaced) for v in verdicts] == [False] * 4 + [True, False]
    assert verdicts[4].replaced == NAMES and world.log[-1] == ("drop", [0, 1, 2])
    assert rules.state.consecutive == 1 and all(v.credited is None for v in verdicts)


def test_quota_credits_one_of_several_at_random_and_sends_the_rest_back():
    rules, world = _rules("quota", objects_per_scene=3, successes_per_object=1), FakeBin()
    rules.start(world)
    rules.begin(world)
    world.receptacle |= {0, 1}
    verdict = rules.settle(_result("multiple", ("a", "b"), "a"), world)
    assert verdict.credited in {"a", "b"}
    other = "b" if verdict.credited == "a" else "a"
    assert verdict.replaced == [other] and verdict.retired == [verdict.credited]
    assert rules.state.successes == {"a": int(verdict.credited == "a"), "b": int(verdict.credited == "b"), "c": 0}


def test_quota_retires_an_object_tried_too_often_short_of_its_quota():
    rules, world = _rules("quota", names=["a"], max_attempts_per_object=3, max_consecutive_failures=10), FakeBin()
    rules.start(world)
    verdicts = [_fail(rules, world, "empty") for _ in range(3)]
    assert rules.state.attempts_of == {"a": 3} and verdicts[-1].retired == ["a"]
    assert rules.done and rules.attempts_left() == 0


def test_an_invalid_attempt_does_not_count_and_rebuilds_the_scene():
    rules, world = _rules("quota", objects_per_scene=2), FakeBin()
    rules.start(world)
    verdict = _fail(rules, world, "invalid")
    assert not verdict.counted and world.log[-1][0] == "rebuild"
    assert verdict.replaced == [NAMES[i] for i in sorted(world.active)]
    assert rules.state.consecutive == 0 and sum(rules.state.attempts_of.values()) == 0 and rules.state.attempt == 1


def test_uncredited_objects_in_the_receptacle_and_strays_go_back_into_the_bin():
    rules, world = _rules("quota", objects_per_scene=3), FakeBin()
    rules.start(world)
    rules.begin(world)
    world.receptacle.add(0)
    world.outside.add(2)
    verdict = rules.settle(_result("wrong_object", ("a",), "b"), world)
    assert world.log[-2:] == [("drop", [0]), ("drop", [2])]
    assert verdict.replaced == ["c"]  # the rows list the strays, as they always have
    assert world.active == {0, 1, 2} and verdict.focus == "b" and rules.state.attempts_of["b"] == 1


def test_attempts_count_a_no_grasp_as_a_trial_and_move_on_after_the_last():
    rules, world = _rules("attempts", names=["a", "b"], attempts_per_object=2), FakeBin()
    rules.start(world)
    first = next(iter(world.active))
    drops = len(world.log)
    verdict = _fail(rules, world)
    assert world.log[drops] == ("drop", [first])  # every trial from a fresh pose
    assert verdict.focus == NAMES[first] and rules.state.attempts_of[NAMES[first]] == 1 and verdict.retired == []
    verdict = _succeed(rules, world, first)
    assert verdict.credited == NAMES[first] and verdict.retired == [NAMES[first]]
    second = next(iter(world.active))
    assert second != first and rules.attempts_left() == 2
    _fail(rules, world)
    _fail(rules, world)
    assert rules.done and rules.state.attempts_of == {"a": 2, "b": 2} and rules.attempts_left() == 0


def test_attempts_are_single_object():
    assert AttemptsRules.problems(Protocol(name="p", kind="attempts", objects_per_scene=2))[0][0] == "objects_per_scene"
    assert AttemptsRules.problems(Protocol(name="p", kind="attempts")) == []


def test_clear_ends_a_round_on_no_grasp_and_after_two_failures_then_the_set():
    rules, world = _rules("clear", names=list("abcdef"), objects_per_scene=3, rounds=3, max_consecutive_failures=2,
                          require_target=False), FakeBin()
    rules.start(world)
    assert rules.state.round == 1 and len(world.active) == 3
    in_round = sorted(world.active)
    verdict = _fail(rules, world)  # no_grasp: the round ends at once
    assert rules.state.round == 2 and rules.state.consecutive == 0
    assert verdict.retired == sorted(rules.names[i] for i in set(in_round) - world.active)  # drawn again: not retired
    assert _fail(rules, world, "empty").consecutive == 0 and rules.state.round == 2
    verdict = _fail(rules, world, "empty")
    assert verdict.consecutive == 1 and rules.state.round == 3 and rules.state.consecutive == 0
    assert not rules.done
    _fail(rules, world)
    assert rules.done and world.active == set() and rules.attempts_left() == 0


def test_clear_removes_what_is_grasped_without_placing_back_and_a_bin_emptied_ends_the_round():
    rules, world = _rules("clear", names=list("abcd"), objects_per_scene=2, rounds=2), FakeBin()
    rules.start(world)
    first, second = sorted(world.active)
    verdict = _succeed(rules, world, first)
    assert verdict.replaced == [] and verdict.retired == [rules.names[first]] and world.active == {second}
    rules.begin(world)
    world.outside.add(second)  # knocked out of the bin: gone, not dropped back
    verdict = rules.settle(_result("pushed", (), rules.names[second]), world)
    assert verdict.replaced == [] and rules.state.round == 2 and len(world.active) == 2


def test_a_packed_round_that_cannot_set_everything_upright_says_so_in_the_next_row():
    rules, world = _rules("clear", objects_per_scene=3, placement="packed", max_consecutive_failures=2), FakeBin({1})
    rules.start(world)
    assert [(how, sorted(indices)) for how, indices in world.log] == [("upright", [0, 1, 2])] and rules.state.notes
    verdict = _fail(rules, world, "empty")
    assert verdict.notes == ["round 1: no free upright spot for [1]: dropped in instead"]
    assert rules.state.notes == []
    verdict = _fail(rules, world, "empty")  # the second failure ends the round: round 2's placement is in its row
    assert verdict.notes == ["round 2: no free upright spot for [1]: dropped in instead"]


def test_estimates_of_the_attempts_left():
    assert QuotaRules.planned(Protocol(name="q", successes_per_object=10), 20) == 200
    assert QuotaRules.planned(Protocol(name="q", successes_per_object=10, max_attempts=150), 20) == 150
    assert AttemptsRules.planned(Protocol(name="h", kind="attempts", attempts_per_object=10), 15) == 150
    assert ClearRules.planned(Protocol(name="c", kind="clear", objects_per_scene=5, rounds=20), 25) == 100
    rules, world = _rules("quota", objects_per_scene=2, successes_per_object=2), FakeBin()
    rules.start(world)
    assert rules.attempts_left() == 6
    _succeed(rules, world, sorted(world.active)[0])
    _fail(rules, world, "empty")
    assert rules.attempts_left() == 5  # a failure brings no object nearer its quota
    clear, bin_ = _rules("clear", names=list("abcde"), objects_per_scene=3, rounds=2), FakeBin()
    assert clear.attempts_left() == 6
    clear.start(bin_)
    _succeed(clear, bin_, sorted(bin_.active)[0])
    assert clear.attempts_left(bin_) == 3 + 2  # one more round, and two objects left in this one


def test_the_state_survives_a_checkpoint_as_json():
    def play(rules: Rules, world: FakeBin, count: int) -> list:
        return [_succeed(rules, world, sorted(world.active)[0]) if k % 3 else _fail(rules, world, "empty")
                for k in range(count)]

    whole, world = _rules("quota", objects_per_scene=2, successes_per_object=2, seed=4), FakeBin()
    whole.start(world)
    play(whole, world, 3)
    saved = json.loads(json.dumps({"counters": whole.state.__dict__, "rng": whole._rng.bit_generator.state}))
    resumed = _rules("quota", objects_per_scene=2, successes_per_object=2, seed=99)
    resumed.state = Counters(**saved["counters"])
    resumed._rng.bit_generator.state = saved["rng"]
    twin = FakeBin()
    twin._active = set(world.active)
    assert play(resumed, twin, 3) == play(whole, world, 3)
    assert resumed.state == whole.state


def test_each_kind_adds_its_own_summary_columns():
    def cell(rows: list[tuple[str, str, str]], protocol: str) -> pd.DataFrame:
        return pd.DataFrame([{"set_id": "s", "group": "known", "object": obj, "credited": credited, "round": rnd,
                              "outcome": "success" if credited else "empty", "counted": True, "protocol": protocol}
                             for obj, credited, rnd in rows])

    quota = Protocol(name="q", successes_per_object=2, objects_used=3)
    columns = QuotaRules.summary_columns(quota, cell([("a", "a", "0"), ("a", "a", "0"), ("b", "b", "0"),
                                                      ("c", "", "0")], "q"))
    assert columns == {"objects_short_of_quota": 2, "short_of_quota": "b 1/2; c 0/2"}
    clear = Protocol(name="c", kind="clear", objects_per_scene=5)
    columns = ClearRules.summary_columns(clear, cell([("a", "a", "1"), ("b", "", "1"), ("c", "c", "2")], "c"))
    assert columns == {"percent_cleared": pytest.approx(100.0 * 2 / 10)}
    assert AttemptsRules.summary_columns(Protocol(name="h", kind="attempts"), cell([("a", "a", "0")], "h")) == {}
