"""Policies by name: the built-in ones and any that a package registers under the
``harness.policies`` entry-point group."""

from __future__ import annotations

from importlib.metadata import entry_points

from harness.contract import HarnessError, Policy
from policies.baselines import HeuristicPolicy, RandomPolicy
from policies.ceiling import CeilingPolicy
from policies.learned import AFFGAPolicy, RectanglePolicy, TrianglePolicy
from policies.oracle import OraclePolicy
from policies.remote import RemotePolicy

BUILTIN: dict[str, type[Policy]] = {
    cls.name: cls for cls in (OraclePolicy, CeilingPolicy, RandomPolicy, HeuristicPolicy, AFFGAPolicy, TrianglePolicy,
                              RectanglePolicy, RemotePolicy)
}
ENTRY_POINT_GROUP = "harness.policies"


def available() -> dict[str, type[Policy]]:
    policies = dict(BUILTIN)
    for entry in entry_points(group=ENTRY_POINT_GROUP):
        policies.setdefault(entry.name, entry.load())
    return policies


def make_policy(name: str, **options) -> Policy:
    """A policy by name; ``options`` (e.g. ``weights``) go to its constructor."""
    policies = available()
    if name not in policies:
        raise HarnessError(f"unknown policy {name!r}; available: {', '.join(sorted(policies))}")
    try:
        return policies[name](**options)
    except TypeError as exc:
        raise HarnessError(f"policy {name!r} does not take {sorted(options)}: {exc}") from exc
    except ValueError as exc:  # an option's text that the constructor cannot read as its type
        raise HarnessError(f"policy {name!r} cannot take the options {options}: {exc}") from exc
