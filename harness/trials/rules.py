"""Protocol rules, one small class per ``kind``, behind one interface.

The runner keeps only the loop (observe, trial, rules, row, checkpoint); what a round is, what an
attempt credits, places back and retires, when a set ends and how many attempts are still to come
are decided here, in the shape of mink's task classes: a small abstract base with a few methods,
one subclass per kind and a registry by kind (:func:`rules_for`).

- :class:`QuotaRules` (``quota``), paper A (OAR / AFFGA-Net): M objects in the workspace, each grasped
  until it reaches its quota of successes; five failures in a row and the objects are placed again.
- :class:`AttemptsRules` (``attempts``), paper B (triangle strategy / improved DeeplabV3+): a fixed
  number of single-object trials per object, each from a fresh pose.
- :class:`ClearRules` (``clear``), VGN / GIGA clear-the-bin: rounds of M objects, each round ending when
  the bin is empty, the policy proposes nothing, or after two failures in a row.

Rules never touch physics: they act on a :class:`Workspace` (the runner's scene, a fake in the tests)
and keep everything a ``--resume`` needs in :class:`Counters`, which the runner checkpoints as JSON.
They draw from the set's one generator in a fixed order (a round's objects, crediting several
objects), interleaved with the workspace's placements, which draw from the same generator.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar
from typing import Protocol as Interface

import numpy as np

from harness.contract import HarnessError

if TYPE_CHECKING:
    import pandas as pd

    from harness.trials.protocol import Protocol
    from harness.trials.trial import TrialResult

SUCCESS, MULTIPLE, INVALID = "success", "multiple", "invalid"
"""Values of :class:`harness.sim.execution.Outcome`, as strings so that the rules import no physics."""
NO_GRASP = "no_grasp"
""":data:`harness.trials.trial.NO_GRASP`: the policy proposed nothing usable."""


class Workspace(Interface):
    """What the rules may do to the scene. Placements draw from the set's generator."""

    @property
    def active(self) -> set[int]:
        """Objects in the workspace (indices into the set's objects); the others wait on the shelf."""

    def in_bin(self, index: int) -> bool: ...

    def in_receptacle(self, index: int) -> bool: ...

    def remove(self, index: int) -> None:
        """To the shelf, out of the workspace."""

    def drop(self, indices: list[int]) -> None:
        """Into the bin at random poses (they join the workspace), settled."""

    def place_upright(self, indices: list[int]) -> list[str]:
        """Set down upright at free spots, settled; returns notes on what could not be placed so."""

    def rebuild(self) -> None:
        """Every object to the shelf, then the workspace's objects dropped again (after invalid physics)."""


@dataclass
class Counters:
    """The rules' state: all of it is checkpointed (as JSON) after every attempt."""

    attempt: int = 0
    round: int = 0
    consecutive: int = 0
    successes: dict[str, int] = field(default_factory=dict)
    attempts_of: dict[str, int] = field(default_factory=dict)
    queue: list[int] = field(default_factory=list)
    """Objects waiting to enter the workspace (quota) or to be tried (attempts)."""
    done: bool = False
    notes: list[str] = field(default_factory=list)
    """Said by a placement, waiting for the next row's ``detail``."""


@dataclass
class Verdict:
    """What the rules made of one attempt, for its row."""

    credited: str | None
    focus: str | None
    """The object the attempt was about: the credited one, else the planned target."""
    counted: bool
    consecutive: int
    """Failures in a row before this attempt."""
    replaced: list[str]
    retired: list[str]
    """Objects that left the workspace for good (or until the next round)."""
    notes: list[str]


RULES: dict[str, type[Rules]] = {}
"""The rules class of each protocol ``kind``, in the order they are documented."""


class Rules(ABC):
    """One protocol kind's rules over one set: start, judge each attempt, end, estimate what is left."""

    kind: ClassVar[str]

    def __init_subclass__(cls, **kwargs: object) -> None:
        super().__init_subclass__(**kwargs)
        RULES[cls.kind] = cls

    def __init__(self, protocol: Protocol, names: list[str], rng: np.random.Generator | None = None) -> None:
        """``rng``: the set's generator (None where nothing is drawn, e.g. for an estimate)."""
        self.protocol, self.names, self.rng = protocol, names, rng
        self.state = Counters()
        self._at_start: set[int] = set()

    # ------------------------------------------------------------ the interface

    def start(self, world: Workspace) -> None:
        """A fresh set: the objects' order, then the first round."""
        order = [int(i) for i in self._rng.permutation(len(self.names))]
        self.state.successes = {n: 0 for n in self.names}
        self.state.attempts_of = {n: 0 for n in self.names}
        self.state.queue = order
        self.start_round(world)

    @abstractmethod
    def start_round(self, world: Workspace) -> None:
        """Bring the next objects into the workspace (or end the set when there are none)."""

    def begin(self, world: Workspace) -> int | None:
        """Before an attempt; returns the target when one object is in the workspace."""
        self._at_start = set(world.active)
        return next(iter(world.active)) if len(world.active) == 1 else None

    def settle(self, result: TrialResult, world: Workspace) -> Verdict:
        """Take an attempt's result: credit, place back, retire, move on. Returns what the row says."""
        state = self.state
        state.attempt += 1
        credited = self.credit(result)
        replaced: list[int] = []
        counted = result.outcome != INVALID
        before = state.consecutive
        in_receptacle = [i for i in sorted(world.active) if world.in_receptacle(i)]
        if result.outcome == INVALID:
            world.rebuild()  # the attempt does not count; the scene is rebuilt from scratch
            replaced = sorted(world.active)
        elif credited is not None:
            state.consecutive = 0
            state.successes[credited] += 1
            index = self.names.index(credited)
            replaced = self._after_success(index, [i for i in in_receptacle if i != index], world)
        else:
            state.consecutive += 1
            replaced = self._after_failure(in_receptacle, world)
        focus = credited or (result.attempt.target if result.attempt else None)
        if focus is None and len(self._at_start) == 1:
            focus = self.names[next(iter(self._at_start))]
        if focus in state.attempts_of and counted:
            state.attempts_of[focus] += 1
        self._advance(result, world)
        if state.attempt >= self.protocol.max_attempts:
            state.done = True
        notes, state.notes = state.notes, []
        return Verdict(credited=credited, focus=focus, counted=counted, consecutive=before,
                       replaced=[self.names[i] for i in replaced],
                       retired=sorted(self.names[i] for i in self._at_start - world.active), notes=notes)

    @property
    def done(self) -> bool:
        """The set has ended: no objects left, no rounds left, or the attempt cap reached."""
        return self.state.done

    def attempts_left(self, world: Workspace | None = None) -> int:
        """An estimate of the attempts still to come (the progress bar's total), within the cap."""
        if self.state.done:
            return 0
        return max(0, min(self.protocol.max_attempts - self.state.attempt, self._left(world)))

    @classmethod
    def planned(cls, protocol: Protocol, objects: int) -> int:
        """The estimate for a set of ``objects`` objects that has not started."""
        return cls(protocol, [f"object {i}" for i in range(objects)]).attempts_left()

    @classmethod
    def summary_columns(cls, protocol: Protocol, cell: pd.DataFrame) -> dict[str, object]:
        """This kind's own columns of a summary row, from the cell's rows (``counted`` as bool)."""
        return {}

    @classmethod
    def problems(cls, protocol: Protocol) -> list[tuple[str, str]]:
        """Fields this kind does not allow, as (field, what is allowed)."""
        return []

    # ------------------------------------------------------------ shared rules

    def credit(self, result: TrialResult) -> str | None:
        """The object the attempt is credited with: the success's, or, for several objects in one
        grasp (paper A), one at random of those that came to rest in the receptacle."""
        attempt = result.attempt
        if attempt is None:
            return None
        if result.outcome == SUCCESS:
            return attempt.transported[0]
        if result.outcome == MULTIPLE and self.protocol.multiple_counts_as_success:
            return str(self._rng.choice(sorted(attempt.transported))) if attempt.transported else None
        return None

    @property
    def _rng(self) -> np.random.Generator:
        if self.rng is None:
            raise HarnessError(f"{type(self).__name__} was made without a generator and cannot draw")
        return self.rng

    def _fill(self, world: Workspace) -> None:
        """Bring objects from the queue into the workspace until it holds M; none left ends the set."""
        entering: list[int] = []
        while self.state.queue and len(world.active) + len(entering) < self.protocol.objects_per_scene:
            entering.append(self.state.queue.pop(0))
        if entering:
            world.drop(entering)
        if not world.active:
            self.state.done = True

    def _put_back(self, in_receptacle: list[int], world: Workspace) -> list[int]:
        """Transported but not credited: back into the bin; objects that left the bin are dropped again.
        Returns the latter (the rows have always listed only those as replaced)."""
        for index in in_receptacle:
            world.remove(index)
            world.drop([index])
        strays = [i for i in sorted(world.active) if not world.in_bin(i)]
        if strays:
            world.drop(strays)
        return strays

    @abstractmethod
    def _after_success(self, index: int, others: list[int], world: Workspace) -> list[int]:
        """The credited object ``index`` and ``others`` in the receptacle; returns the objects placed back."""

    @abstractmethod
    def _after_failure(self, in_receptacle: list[int], world: Workspace) -> list[int]:
        """Nothing credited; returns the objects placed back."""

    @abstractmethod
    def _advance(self, result: TrialResult, world: Workspace) -> None:
        """Retire objects, bring in the next ones, end rounds and the set."""

    @abstractmethod
    def _left(self, world: Workspace | None) -> int:
        """Attempts still to come, before the cap."""


class QuotaRules(Rules):
    """Paper A (OAR / AFFGA-Net): each object grasped ``successes_per_object`` times among M in the
    workspace; ``max_consecutive_failures`` failures in a row and they are placed again; an object
    tried ``max_attempts_per_object`` times short of its quota is retired (and reported)."""

    kind = "quota"

    def start_round(self, world: Workspace) -> None:
        self._fill(world)

    def _after_success(self, index: int, others: list[int], world: Workspace) -> list[int]:
        world.remove(index)
        for i in others:
            world.remove(i)
        back = list(others)  # several in one grasp: the uncredited go back (paper A)
        if self.state.successes[self.names[index]] < self.protocol.successes_per_object:
            back.append(index)
        if back:
            world.drop(back)
        return back

    def _after_failure(self, in_receptacle: list[int], world: Workspace) -> list[int]:
        replaced = self._put_back(in_receptacle, world)
        if self.state.consecutive >= self.protocol.max_consecutive_failures:
            world.drop(sorted(world.active))
            replaced = sorted(world.active)
            self.state.consecutive = 0
        return replaced

    def _advance(self, result: TrialResult, world: Workspace) -> None:
        for index in sorted(world.active):
            if self._given_up(self.names[index]):
                world.remove(index)
        self.start_round(world)

    def _given_up(self, name: str) -> bool:
        state, protocol = self.state, self.protocol
        return (state.attempts_of.get(name, 0) >= protocol.max_attempts_per_object
                and state.successes.get(name, 0) < protocol.successes_per_object)

    def _left(self, world: Workspace | None) -> int:
        quota = self.protocol.successes_per_object
        return sum(0 if self._given_up(n) else max(0, quota - self.state.successes.get(n, 0)) for n in self.names)

    @classmethod
    def summary_columns(cls, protocol: Protocol, cell: pd.DataFrame) -> dict[str, object]:
        """Objects short of their quota, counted and named (e.g. ``051_large_clamp 7/10``)."""
        counted = cell[cell["counted"]]
        credited = counted[counted["credited"] != ""].groupby(["set_id", "credited"]).size()
        short = int((credited < protocol.successes_per_object).sum())
        return {"objects_short_of_quota": short + _never_credited(cell, credited, protocol),
                "short_of_quota": _short_list(counted, credited, protocol)}


class AttemptsRules(Rules):
    """Paper B (triangle strategy / improved DeeplabV3+): ``attempts_per_object`` single-object trials
    of each object, each from a fresh random pose; a ``no_grasp`` step uses one of them."""

    kind = "attempts"

    def start_round(self, world: Workspace) -> None:
        self._fill(world)

    def begin(self, world: Workspace) -> int | None:
        world.drop(sorted(world.active))  # every trial starts from a fresh random pose
        return super().begin(world)

    def _after_success(self, index: int, others: list[int], world: Workspace) -> list[int]:
        return []  # the object stays; the next trial drops it afresh

    def _after_failure(self, in_receptacle: list[int], world: Workspace) -> list[int]:
        return self._put_back(in_receptacle, world)

    def _advance(self, result: TrialResult, world: Workspace) -> None:
        current = next(iter(world.active), None)
        if current is not None and self.state.attempts_of[self.names[current]] >= self.protocol.attempts_per_object:
            world.remove(current)
        self.start_round(world)

    def _left(self, world: Workspace | None) -> int:
        return sum(max(0, self.protocol.attempts_per_object - self.state.attempts_of.get(n, 0)) for n in self.names)

    @classmethod
    def problems(cls, protocol: Protocol) -> list[tuple[str, str]]:
        if protocol.objects_per_scene != 1:
            return [("objects_per_scene", "paper B's repeated trials are single-object: use 1 with kind = 'attempts'")]
        return []


class ClearRules(Rules):
    """VGN / GIGA clear-the-bin: ``rounds`` rounds of M objects dropped (pile) or set upright (packed);
    whatever is removed counts; a round ends when the bin is empty, the policy proposes nothing, or after
    ``max_consecutive_failures`` failures in a row."""

    kind = "clear"

    def start_round(self, world: Workspace) -> None:
        state, protocol = self.state, self.protocol
        for index in list(world.active):
            world.remove(index)
        if state.round >= protocol.rounds:
            state.done = True
            return
        count = min(protocol.objects_per_scene, len(self.names))
        chosen = [int(i) for i in self._rng.choice(len(self.names), size=count, replace=False)]
        state.round += 1
        state.consecutive = 0
        if protocol.placement == "packed":
            state.notes += [f"round {state.round}: {note}" for note in world.place_upright(chosen)]
        else:
            world.drop(chosen)

    def _after_success(self, index: int, others: list[int], world: Workspace) -> list[int]:
        world.remove(index)
        for i in others:
            world.remove(i)
        return []

    def _after_failure(self, in_receptacle: list[int], world: Workspace) -> list[int]:
        for index in in_receptacle:  # removed from the bin all the same
            world.remove(index)
        for index in [i for i in sorted(world.active) if not world.in_bin(i)]:
            world.remove(index)
        return []

    def _advance(self, result: TrialResult, world: Workspace) -> None:
        if (not world.active or result.outcome == NO_GRASP
                or self.state.consecutive >= self.protocol.max_consecutive_failures):
            self.start_round(world)

    def _left(self, world: Workspace | None) -> int:
        """One attempt per object of every round to come and per object in the bin now (a round that
        ends early, on ``no_grasp`` or failures, takes fewer)."""
        per_round = min(self.protocol.objects_per_scene, len(self.names))
        now = len(world.active) if world is not None and self.state.round else 0
        return (self.protocol.rounds - self.state.round) * per_round + now

    @classmethod
    def summary_columns(cls, protocol: Protocol, cell: pd.DataFrame) -> dict[str, object]:
        """Percent cleared: objects removed over objects presented, all rounds of all sets."""
        counted = cell[cell["counted"]]
        successes = int((counted["outcome"] == SUCCESS).sum())
        rounds = cell.groupby("set_id")["round"].apply(lambda r: r.astype(int).max()).sum()
        return {"percent_cleared": 100.0 * successes / max(1, rounds * protocol.objects_per_scene)}


def rules_for(protocol: Protocol) -> type[Rules]:
    """The rules class of the protocol's kind."""
    try:
        return RULES[protocol.kind]
    except KeyError:
        raise HarnessError(f"protocol {protocol.name!r}: no rules for kind {protocol.kind!r}; "
                           f"the kinds are {', '.join(RULES)}") from None


def _short_list(counted: pd.DataFrame, credited: pd.Series, protocol: Protocol) -> str:
    """Objects below their quota with what they reached, e.g. ``051_large_clamp 7/10``, for tables."""
    tried = counted[counted["object"] != ""].groupby(["set_id", "object"]).size()
    short = []
    for (set_id, name) in tried.index:
        got = int(credited.get((set_id, name), 0))
        if got < protocol.successes_per_object:
            short.append(f"{name} {got}/{protocol.successes_per_object}")
    return "; ".join(sorted(short))


def _never_credited(cell: pd.DataFrame, credited: pd.Series, protocol: Protocol) -> int:
    """Objects a set used but never grasped (they have no credited row at all)."""
    from harness.sim import assets

    missing = 0
    for set_id, rows in cell.groupby("set_id"):
        group = rows["group"].iloc[0]
        used = protocol.objects_used or len(assets.load_object_set(group).objects)
        got = credited.loc[set_id].index.nunique() if set_id in credited.index.get_level_values(0) else 0
        missing += max(0, used - got)
    return missing
