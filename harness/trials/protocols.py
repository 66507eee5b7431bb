"""Trial protocols as data: TOML files in ``protocols/``, validated on load.

Every rule the papers define is a field whose default is the paper's value; a file sets
what differs and ``--override field=value`` changes one from the command line. Errors
name the file, the field and what is allowed.
"""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path
from typing import Any

from harness.paths import shipped
from harness.trials.protocol import Protocol, ProtocolError
from harness.trials.rules import RULES

PROTOCOLS_DIR = shipped("protocols")
PLACEMENTS = ("pile", "packed")


_TYPES = {f.name: f.type for f in dataclasses.fields(Protocol)}
_SETTABLE = [f.name for f in dataclasses.fields(Protocol) if f.name not in ("name", "source", "text")]


def _check(protocol: Protocol, where: str) -> None:
    def fail(name: str, allowed: str) -> None:
        raise ProtocolError(f"{where}: field '{name}' = {getattr(protocol, name)!r} is not allowed; {allowed}")

    if protocol.kind not in RULES:
        fail("kind", f"use one of {', '.join(RULES)}")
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
    for name, allowed in RULES[protocol.kind].problems(protocol):
        fail(name, allowed)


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
    _check(Protocol(name=name, text=text, source=Path(where), **values), where)  # the file's own faults first
    if not overrides:
        return Protocol(name=name, text=text, source=Path(where), **values)
    for key, value in overrides.items():
        if key not in _SETTABLE or key == "paper_reference":
            raise ProtocolError(f"--override {key}: no such field; the fields are: {', '.join(_SETTABLE)}")
        values[key] = _coerce(key, value, f"--override {key}")
    protocol = Protocol(name=name, text=text, source=Path(where), **values)
    # A rule the command line broke is the command line's fault, not the file's.
    _check(protocol, "--override " + ", ".join(f"{k}={v}" for k, v in overrides.items()) + f" (on {where})")
    return protocol


def available() -> list[str]:
    return sorted(p.stem for p in PROTOCOLS_DIR.glob("*.toml"))


def load(name_or_path: str, overrides: dict[str, str] | None = None) -> Protocol:
    """A protocol by name (``protocols/NAME.toml``) or path, with overrides applied."""
    path = Path(name_or_path)
    if not path.suffix:
        path = PROTOCOLS_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        raise ProtocolError(f"no protocol {name_or_path!r} ({path} does not exist); "
                            f"available: {', '.join(available())}")
    return parse(path.read_text(), str(path), path.stem, overrides)


def parse_overrides(pairs: list[str]) -> dict[str, str]:
    overrides = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise ProtocolError(f"--override {pair!r}: write it as field=value")
        overrides[key.strip()] = value.strip()
    return overrides
