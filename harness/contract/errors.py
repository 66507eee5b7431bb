"""The harness's own exception types, so callers and tests can tell bad input from bugs."""

from __future__ import annotations


class HarnessError(Exception):
    """Base class: an error the user can act on; the message says what to change."""


class AssetError(HarnessError):
    """A mesh or object set that cannot be loaded, repaired or decomposed."""


class ObjectSetError(HarnessError):
    """An unknown object set, or a request the set cannot satisfy."""


class SceneError(HarnessError):
    """A scene that cannot be built or settled."""


class RenderingError(HarnessError):
    """No headless OpenGL backend works on this machine."""


class PolicyError(HarnessError):
    """A policy asked to do what it cannot (e.g. an oracle without ground truth, a map of the wrong shape)."""
