"""Serve a registered policy over the wire protocol of :mod:`harness.contract.wire`.

``python -m harness serve-policy --policy NAME --port P``: the policy plans in this process and a
harness anywhere on the machine uses it with ``--policy remote --policy-option url=http://127.0.0.1:P``.
One request at a time, in order, so a served policy sees steps exactly as an in-process one does:
``POST /plan_again`` with the body of the step's ``/plan`` hands the policy the very observation it
planned from, so that it can reuse what it computed for it (a network policy its maps).
"""

from __future__ import annotations

import json
import traceback
from http.server import BaseHTTPRequestHandler, HTTPServer

import numpy as np

from harness.contract import HarnessError, Policy, PolicyError
from harness.contract.wire import decode_request, encode_candidates


def make_server(policy: Policy, host: str = "127.0.0.1", port: int = 8765, quiet: bool = True) -> HTTPServer:
    """An HTTP server (not yet serving) for ``policy``; ``port`` 0 picks a free one (``server.server_port``)."""
    if policy.needs_ground_truth:
        raise HarnessError(f"{policy.name} is privileged: it needs the scene's ground truth, which does not travel "
                           "over the wire; serve a policy that plans from the observation")

    plans_again = type(policy).plan_again is not Policy.plan_again
    planned: dict = {}
    """The last ``/plan``: its body and the observation and jaws decoded from it."""

    class Handler(BaseHTTPRequestHandler):
        def log_message(self, format: str, *args) -> None:
            if not quiet:
                super().log_message(format, *args)

        def _reply(self, status: int, body: dict | bytes) -> None:
            data = body if isinstance(body, bytes) else json.dumps(body).encode()
            self.send_response(status)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data)

        def do_GET(self) -> None:
            if self.path.rstrip("/") == "/info":
                self._reply(200, {"name": policy.name, "representation": policy.representation,
                                  "inputs": policy.inputs})
            else:
                self._reply(404, {"error": f"no {self.path}; use POST /plan or GET /info"})

        def do_POST(self) -> None:
            route = self.path.rstrip("/")
            if route not in ("/plan", "/plan_again"):
                self._reply(404, {"error": f"no {self.path}; use POST /plan, POST /plan_again or GET /info"})
                return
            try:
                body = self.rfile.read(int(self.headers.get("Content-Length", 0)))
                if route == "/plan_again" and planned.get("body") == body:
                    observation, jaws = planned["observation"], planned["jaws"]
                else:
                    observation, jaws, seed = decode_request(body)
                if route == "/plan":
                    policy.reset(np.random.default_rng(seed))
                    candidates = list(policy.plan(observation, jaws, None))
                    planned.update(body=body, observation=observation, jaws=jaws)
                else:
                    candidates = list(policy.plan_again(observation, jaws))
                answer = encode_candidates(candidates, policy.defers_shallow_grasps(jaws),
                                           plans_again and route == "/plan")
            except PolicyError as exc:
                self._reply(400, {"error": str(exc)})
            except Exception as exc:  # the policy's own failure goes back to the harness, which records it
                self._reply(500, {"error": f"{type(exc).__name__}: {exc}; {traceback.format_exc(limit=2)}"})
            else:
                self._reply(200, answer)

    return HTTPServer((host, port), Handler)
