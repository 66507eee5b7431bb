"""Trial protocols as data: TOML files in ``protocols/``, validated on load.

Every rule the papers define is a field whose default is the paper's value; a file sets
what differs and ``--override field=value`` changes one from the command line. Errors
name the file, the field and what is allowed.
"""

from __future__ import annotations

import dataclasses
import hashlib
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from harness.contract import HarnessError

PROTOCOLS_DIR = Path(__file__).resolve().parents[2] / "protocols"
KINDS = ("quota", "attempts", "clear")
PLACEMENTS = ("pile", "packed")


class ProtocolError(HarnessError):
    """A protocol file or override that breaks the rules of the format."""


@dataclass(frozen=True)
class Protocol:
    name: str
    kind: str = "quota"
    """``quota``: paper A, grasp each object ``successes_per_object`` times; ``attempts``: paper B,
    ``attempts_per_object`` single-object trials each; ``clear``: VGN / GIGA clear-the-bin rounds."""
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


_TYPES = {f.name: f.type for f in dataclasses.fields(Protocol)}
_SETTABLE = [f.name for f in dataclasses.fields(Protocol) if f.name not in ("name", "source", "text")]


def _check(protocol: Protocol, where: str) -> None:
    def fail(name: str, allowed: str) -> None:
        raise ProtocolError(f"{where}: field '{name}' = {getattr(protocol, name)!r} is not allowed; {allowed}")

    if protocol.kind not in KINDS:
        fail("kind", f"use one of {', '.join(KINDS)}")
    if protocol.placement not in PLACEMENTS:
        fail("placement", f"use one of {', '.join(PLACEMENTS)}")
    for name in ("objects_per_scene", "successes_per_object", "attempts_per_object", "max_attempts", "rounds",
                 "max_attempts_per_object"):
        if getattr(protocol, name) < 1:
            fail(name, "it must be a whole number of at least 1")
    if protocol.objects_used < 0:
        fail("objects_used", "it must be 0 (all) or a positive number")
    if protocol.max_consecutive_failures < 1:
        fail("max_consecutive_failures", "it must be at least 1")
    if not 0.0 <= protocol.confidence_threshold < 1.0:
        fail("confidence_threshold", "it must be in [0, 1)")
    if not 0.0 <= protocol.jaw_clearance_m <= 0.05:
        fail("jaw_clearance_m", "it must be between 0 and 0.05 m")
    if not protocol.policy_timeout_s >= 0:
        fail("policy_timeout_s", "it must be 0 (no limit) or a positive number of seconds")
    if not protocol.groups:
        fail("groups", "name at least one object set")
    if protocol.kind == "attempts" and protocol.objects_per_scene != 1:
        fail("objects_per_scene", "paper B's repeated trials are single-object: use 1 with kind = 'attempts'")


def _coerce(name: str, value: Any, where: str) -> Any:
    """Convert a TOML or command-line value to the field's type, or say what was expected."""
    expected = _TYPES[name]
    try:
        if expected in ("int",):
            if isinstance(value, bool) or (isinstance(value, float) and not value.is_integer()):
                raise ValueError
            return int(value)
        if expected in ("float",):
            if isinstance(value, bool):
                raise ValueError
            return float(value)
        if expected in ("bool",):
            if isinstance(value, str):
                if value.lower() not in ("true", "false"):
                    raise ValueError
                return value.lower() == "true"
            if not isinstance(value, bool):
                raise ValueError
            return value
        if expected.startswith("tuple"):
            items = value.split(",") if isinstance(value, str) else value
            if not isinstance(items, list | tuple) or not all(isinstance(i, str) for i in items):
                raise ValueError
            return tuple(i.strip() for i in items)
        if expected.startswith("dict"):
            if not isinstance(value, dict):
                raise ValueError
            return value
        if not isinstance(value, str):
            raise ValueError
        return value
    except (TypeError, ValueError):
        raise ProtocolError(f"{where}: field '{name}' must be {expected}, got {value!r}") from None


def parse(text: str, where: str, name: str, overrides: dict[str, str] | None = None) -> Protocol:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ProtocolError(f"{where}: not valid TOML ({exc})") from exc
    unknown = sorted(set(data) - set(_SETTABLE))
    if unknown:
        raise ProtocolError(f"{where}: unknown field(s) {unknown}; the fields are: {', '.join(_SETTABLE)}")
    values = {key: _coerce(key, value, where) for key, value in data.items()}
    for key, value in (overrides or {}).items():
        if key not in _SETTABLE or key == "paper_reference":
            raise ProtocolError(f"--override {key}: no such field; the fields are: {', '.join(_SETTABLE)}")
        values[key] = _coerce(key, value, f"--override {key}")
    protocol = Protocol(name=name, text=text, source=Path(where), **values)
    _check(protocol, where)
    return protocol


def available() -> list[str]:
    return sorted(p.stem for p in PROTOCOLS_DIR.glob("*.toml"))


def load(name_or_path: str, overrides: dict[str, str] | None = None) -> Protocol:
    """A protocol by name (``protocols/NAME.toml``) or path, with overrides applied."""
    path = Path(name_or_path)
    if not path.suffix:
        path = PROTOCOLS_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        raise ProtocolError(f"no protocol {name_or_path!r} ({path} does not exist); available: {', '.join(available())}")
    return parse(path.read_text(), str(path), path.stem, overrides)


def parse_overrides(pairs: list[str]) -> dict[str, str]:
    overrides = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise ProtocolError(f"--override {pair!r}: write it as field=value")
        overrides[key.strip()] = value.strip()
    return overrides
