"""Serve a registered policy over the wire protocol of :mod:`harness.contract.wire`.

``python -m harness serve-policy --policy NAME --port P``: the policy plans in this process and a
harness anywhere on the machine uses it with ``--policy remote --policy-option url=http://127.0.0.1:P``.
One request at a time, in order, so a served policy sees steps exactly as an in-process one does.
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
            if self.path.rstrip("/") != "/plan":
                self._reply(404, {"error": f"no {self.path}; use POST /plan or GET /info"})
                return
            try:
                observation, jaws, seed = decode_request(self.rfile.read(int(self.headers.get("Content-Length", 0))))
                policy.reset(np.random.default_rng(seed))
                candidates = list(policy.plan(observation, jaws, None))
            except PolicyError as exc:
                self._reply(400, {"error": str(exc)})
            except Exception as exc:  # the policy's own failure goes back to the harness, which records it
                self._reply(500, {"error": f"{type(exc).__name__}: {exc}; {traceback.format_exc(limit=2)}"})
            else:
                self._reply(200, encode_candidates(candidates))

    return HTTPServer((host, port), Handler)
