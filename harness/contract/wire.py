"""The wire protocol of a policy served from another process: HTTP on a local socket.

Why plain HTTP from the standard library: a policy's own environment (another Python, another
torch, a GPU machine) then needs nothing but numpy to speak it, ``curl`` can poke a server, and
no broker or binding has to match versions on both ends.

``POST /plan``, body ``application/x-npz``: one ``numpy.savez`` archive (no pickles) holding

- ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) float32 metres along the optical axis;
- ``intrinsics`` float64 ``[width, height, fx, fy, cx, cy]``; ``camera_pose`` (4, 4) float64,
  world_from_camera with OpenCV camera axes; ``timestamp`` float64;
- ``seed`` int64: the step's random seed, for a policy that draws random numbers;
- the gripper's geometry as :meth:`JawGeometry.to_arrays` writes it, each name prefixed ``jaws_``.

The answer, ``application/json``: ``{"candidates": [...]}``, best first, each an object with a
``representation`` and its fields, all in pixels and radians, plus ``confidence`` in [0, 1]:

- ``image``: ``u, v, theta, width_px`` (optionally ``d1_px, d2_px``);
- ``oar`` (paper A): ``x, y, w, d1, d2, theta``, the grasp centre and the arrow toward the d1 jaw;
- ``triangle`` (paper B): ``x, y, w, theta, d``, the base point, the apex ``w`` away along ``theta``;
- ``rectangle`` (GG-CNN): ``x, y, w, h, theta``.

Two optional flags in the answer carry what a policy in the harness's own process says besides
its candidates (:class:`harness.contract.Policy`), so that a served policy is judged as it would be in
process; a server that sends neither is taken to mean 0 and false:

- ``defers_shallow_grasps``: its :meth:`~harness.contract.Policy.defers_shallow_grasps` for these jaws,
  a whole number of depth steps (true and false are taken as 1 and 0);
- ``plans_again``: it answers ``POST /plan_again``. The harness then sends that request, with the
  same body, when none of the step's candidates can be executed; the answer (the same form) is its
  :meth:`~harness.contract.Policy.plan_again`. A server that never says so is never asked.

An error is any other status with ``{"error": "..."}``. ``GET /info`` answers
``{"name", "representation", "inputs"}``.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from harness.contract.errors import PolicyError
from harness.contract.grasps import ImageGrasp, JawGeometry
from harness.contract.observation import CameraIntrinsics, Observation

CONTENT_TYPE = "application/x-npz"
FIELDS = {
    "image": ("u", "v", "theta", "width_px"),
    "oar": ("x", "y", "w", "d1", "d2", "theta"),
    "triangle": ("x", "y", "w", "theta", "d"),
    "rectangle": ("x", "y", "w", "h", "theta"),
}
"""Each representation's required fields."""


def encode_request(observation: Observation, jaws: JawGeometry, seed: int) -> bytes:
    k = observation.intrinsics
    arrays: dict[str, np.ndarray] = {
        "rgb": np.ascontiguousarray(observation.rgb, np.uint8),
        "depth": np.ascontiguousarray(observation.depth, np.float32),
        "intrinsics": np.array([k.width, k.height, k.fx, k.fy, k.cx, k.cy], float),
        "camera_pose": np.asarray(observation.camera_pose, float),
        "timestamp": np.asarray(observation.timestamp, float),
        "seed": np.asarray(seed, np.int64),
    }
    arrays.update({f"jaws_{name}": value for name, value in jaws.to_arrays().items()})
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)  # type: ignore[arg-type]
    return buffer.getvalue()


def decode_request(body: bytes) -> tuple[Observation, JawGeometry, int]:
    try:
        with np.load(io.BytesIO(body), allow_pickle=False) as archive:
            arrays = {name: archive[name] for name in archive.files}
        width, height, fx, fy, cx, cy = (float(x) for x in arrays["intrinsics"])
        intrinsics = CameraIntrinsics(int(width), int(height), fx, fy, cx, cy)
        observation = Observation(arrays["rgb"], arrays["depth"], intrinsics, arrays["camera_pose"],
                                  float(arrays["timestamp"]))
        jaws = JawGeometry.from_arrays({name[5:]: value for name, value in arrays.items() if name.startswith("jaws_")})
        return observation, jaws, int(arrays["seed"])
    except (KeyError, ValueError, OSError, TypeError) as exc:
        raise PolicyError(f"a malformed plan request ({type(exc).__name__}: {exc})") from exc


def encode_candidates(candidates: list[ImageGrasp], defers_shallow_grasps: int = 0,
                      plans_again: bool = False) -> bytes:
    """Candidates as ``image`` grasps (what a served harness policy returns), with the policy's two flags."""
    rows = []
    for c in candidates:
        row: dict[str, Any] = {"representation": "image", "u": c.u, "v": c.v, "theta": c.theta,
                               "width_px": c.width_px, "confidence": c.confidence}
        if c.jaw_sizes_px is not None:
            row["d1_px"], row["d2_px"] = c.jaw_sizes_px
        rows.append(row)
    return json.dumps({"candidates": rows, "defers_shallow_grasps": int(defers_shallow_grasps),
                       "plans_again": plans_again}).encode()


@dataclass(frozen=True)
class Answer:
    """A decoded answer: each candidate as (representation, fields, confidence), and the policy's flags."""

    rows: list[tuple[str, dict[str, float], float]] = field(default_factory=list)
    defers_shallow_grasps: int = 0
    plans_again: bool = False


def decode_answer(body: bytes) -> Answer:
    """The server's answer. Values are passed on as they are (a NaN or a grasp outside the image is the
    trial's to refuse, with its reason in the row); anything that is not a list of candidates of a known
    representation with numeric fields, or a flag of the wrong kind, is a :class:`PolicyError`."""
    try:
        answer = json.loads(body)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise PolicyError(f"the policy server answered something that is not JSON ({exc})") from exc
    if not isinstance(answer, dict) or not isinstance(answer.get("candidates"), list):
        raise PolicyError('the policy server\'s answer has no list "candidates"')
    rows = []
    for index, row in enumerate(answer["candidates"]):
        if not isinstance(row, dict):
            raise PolicyError(f"candidate #{index} is {type(row).__name__}, not an object")
        kind = row.get("representation", "image")
        if kind not in FIELDS:
            raise PolicyError(f"candidate #{index}: unknown representation {kind!r}; one of {', '.join(FIELDS)}")
        names = FIELDS[kind] + tuple(n for n in ("d1_px", "d2_px") if kind == "image" and n in row)
        values = {name: _number(index, row, name) for name in names}
        rows.append((kind, values, _number(index, row, "confidence") if "confidence" in row else 1.0))
    steps, plans_again = answer.get("defers_shallow_grasps", 0), answer.get("plans_again", False)
    if not isinstance(steps, int) or steps < 0:
        raise PolicyError(f"the policy server's 'defers_shallow_grasps' is {steps!r}, not a whole number of depth "
                          "steps (or true or false)")
    if not isinstance(plans_again, bool):
        raise PolicyError(f"the policy server's 'plans_again' is {plans_again!r}, not true or false")
    return Answer(rows, int(steps), plans_again)


def _number(index: int, row: dict, name: str) -> float:
    value = row.get(name)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise PolicyError(f"candidate #{index} ({row.get('representation', 'image')}): field {name!r} is "
                          f"{'missing' if value is None else repr(value)}, not a number")
    return float(value)
