"""A grasp policy in its own environment, served to the harness: needs only numpy and the standard library.

    python examples/remote_policy_server.py 8765
    python -m harness run --protocol smoke --policy remote --policy-option url=http://127.0.0.1:8765
"""
import io
import json
import sys
from http.server import BaseHTTPRequestHandler, HTTPServer

import numpy as np


def plan(depth):
    """Grasp the nearest surface (the top of the pile) at its centre, across its narrower side (OAR, px)."""
    near = np.isfinite(depth) & (depth < np.nanmin(depth) + 0.01)
    rows, cols = np.nonzero(near)
    spread = [np.ptp(cols) + 1, np.ptp(rows) + 1]
    theta = 0.0 if spread[0] < spread[1] else np.pi / 2
    return [{"representation": "oar", "x": float(cols.mean()), "y": float(rows.mean()), "w": float(min(spread) + 30),
             "d1": 20.0, "d2": 40.0, "theta": t, "confidence": c} for t, c in ((theta, 0.9), (theta + np.pi, 0.8))]


class Handler(BaseHTTPRequestHandler):
    def do_POST(self):
        arrays = np.load(io.BytesIO(self.rfile.read(int(self.headers["Content-Length"]))), allow_pickle=False)
        body = json.dumps({"candidates": plan(arrays["depth"])}).encode()
        self.send_response(200)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)


HTTPServer(("127.0.0.1", int(sys.argv[1])), Handler).serve_forever()
