"""A policy served by another process (``python -m harness serve-policy``, or anyone's server that
speaks :mod:`harness.contract.wire`): the detector stays in its own environment.

Every plan is one HTTP request on a fresh connection, so a server restarted mid-run is simply
used again at the next step. What the server's answer says of its policy (whether it defers shallow
grasps, whether it plans again) holds for that step, as an in-process policy's answers do. Whatever
goes wrong on the wire (no server, a timeout, a connection dropped mid-reply, an answer that is not
candidates) is a :class:`PolicyError` whose message the step's row records; the run goes on.
"""

from __future__ import annotations

import http.client
import json
import math
import socket
import urllib.error
import urllib.request

import numpy as np

from harness.contract import GroundTruth, ImageGrasp, JawGeometry, Observation, Policy, PolicyError
from harness.contract.wire import CONTENT_TYPE, Answer, decode_answer, encode_request
from policies.representations import OAR, Rectangle, Triangle


def to_image_grasp(kind: str, values: dict[str, float], confidence: float) -> ImageGrasp:
    """A wire candidate in the harness's image form, through its representation's own conversion."""
    if kind == "oar":
        return OAR(**values, confidence=confidence).to_image_grasp()
    if kind == "triangle":
        return Triangle(**values, confidence=confidence).to_image_grasp()
    if kind == "rectangle":
        return Rectangle(**values, confidence=confidence).to_image_grasp()
    sizes = (values["d1_px"], values["d2_px"]) if "d1_px" in values and "d2_px" in values else None
    theta = values["theta"] % (2 * math.pi) if math.isfinite(values["theta"]) else values["theta"]
    return ImageGrasp(values["u"], values["v"], theta, values["width_px"], sizes, confidence)


class RemotePolicy(Policy):
    name = "remote"
    representation = "any (the server's)"
    inputs = "rgb-d"

    def __init__(self, url: str = "http://127.0.0.1:8765", timeout_s: float = 60.0) -> None:
        self.url = url.rstrip("/")
        self.timeout_s = float(timeout_s)
        self._step: tuple[Observation, JawGeometry, bytes, Answer] | None = None
        """The step's observation, jaws, request body and the server's answer to it."""

    def info(self) -> dict:
        """What the server says it serves (``GET /info``)."""
        return json.loads(self._call(urllib.request.Request(f"{self.url}/info")))

    def reset(self, rng: np.random.Generator) -> None:
        self._step = None
        super().reset(rng)

    def plan(self, observation: Observation, jaws: JawGeometry,
             ground_truth: GroundTruth | None = None) -> list[ImageGrasp]:
        self._step = None
        body = encode_request(observation, jaws, int(self.rng.integers(2**63 - 1)))
        answer = self._post("plan", body)
        self._step = (observation, jaws, body, answer)
        return [to_image_grasp(*row) for row in answer.rows]

    def defers_shallow_grasps(self, jaws: JawGeometry) -> int:
        return self._step[3].defers_shallow_grasps if self._step is not None and self._step[1] == jaws else 0

    def plan_again(self, observation: Observation, jaws: JawGeometry) -> list[ImageGrasp]:
        """The server's ``/plan_again`` for the step's observation, if its answer to ``/plan`` offered one."""
        if self._step is None or not self._step[3].plans_again:
            return []
        seen, hand, body, _ = self._step
        if seen is not observation or hand != jaws:
            body = encode_request(observation, jaws, int(self.rng.integers(2**63 - 1)))
        return [to_image_grasp(*row) for row in self._post("plan_again", body).rows]

    def _post(self, route: str, body: bytes) -> Answer:
        request = urllib.request.Request(f"{self.url}/{route}", data=body, headers={"Content-Type": CONTENT_TYPE},
                                         method="POST")
        return decode_answer(self._call(request))

    def _call(self, request: urllib.request.Request) -> bytes:
        where = f"the policy server at {self.url}"
        try:
            with urllib.request.urlopen(request, timeout=self.timeout_s) as response:
                return response.read()
        except urllib.error.HTTPError as exc:
            try:
                reason = json.loads(exc.read()).get("error", exc.reason)
            except (ValueError, AttributeError, OSError, http.client.HTTPException):
                reason = exc.reason
            raise PolicyError(f"{where} answered {exc.code}: {reason}") from exc
        except urllib.error.URLError as exc:
            if isinstance(exc.reason, socket.timeout | TimeoutError):
                raise PolicyError(f"{where} did not answer within {self.timeout_s:g} s") from exc
            raise PolicyError(f"no policy server at {self.url} ({exc.reason}); start one with "
                              "python -m harness serve-policy --policy NAME --port PORT") from exc
        except TimeoutError as exc:
            raise PolicyError(f"{where} did not answer within {self.timeout_s:g} s") from exc
        except (http.client.HTTPException, ConnectionError) as exc:
            raise PolicyError(f"{where} dropped the connection mid-reply ({type(exc).__name__}: {exc})") from exc
