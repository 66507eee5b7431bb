"""A policy served from another process: the wire protocol, its faults, and whole runs through it."""

from __future__ import annotations

import json
import math
import os
import subprocess
import threading
import time
import urllib.request
import venv
from http.server import BaseHTTPRequestHandler, HTTPServer
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from harness.contract import CameraIntrinsics, ImageGrasp, JawGeometry, Observation, Policy, PolicyError
from harness.contract.wire import decode_answer, decode_request, encode_request
from harness.serving import make_server
from policies.baselines import HeuristicPolicy
from policies.remote import RemotePolicy

REPO = Path(__file__).resolve().parent.parent
JAWS = JawGeometry(d1=0.02, d2=0.08, jaw_thickness=0.02, max_opening=0.1, reach_below_tcp=0.02, hand="parallel")


def _observation() -> Observation:
    rng = np.random.default_rng(0)
    return Observation(rng.integers(0, 255, (48, 64, 3), dtype=np.uint8), rng.random((48, 64), dtype=np.float32) + 0.5,
                       CameraIntrinsics(64, 48, 60.0, 60.0), np.eye(4), 1.5)


class _Serving:
    """A server on a free local port, in a thread, for the length of a ``with`` block."""

    def __init__(self, server: HTTPServer) -> None:
        self.server = server
        self.url = f"http://127.0.0.1:{server.server_port}"

    def __enter__(self) -> _Serving:
        threading.Thread(target=self.server.serve_forever, daemon=True).start()
        return self

    def __exit__(self, *exc) -> None:
        self.server.shutdown()
        self.server.server_close()


def _faulty(behaviour: str) -> HTTPServer:
    class Handler(BaseHTTPRequestHandler):
        def log_message(self, *args) -> None:
            pass

        def do_POST(self) -> None:
            self.rfile.read(int(self.headers["Content-Length"]))
            bodies = {"malformed": b"{not json", "no list": b'{"candidates": 3}',
                      "unknown kind": json.dumps({"candidates": [{"representation": "ellipse", "x": 1}]}).encode(),
                      "missing field": json.dumps({"candidates": [{"representation": "oar", "x": 1.0}]}).encode(),
                      "bad flag": json.dumps({"candidates": [], "plans_again": "yes"}).encode(),
                      "bad steps": json.dumps({"candidates": [], "defers_shallow_grasps": 2.5}).encode(),
                      "out of range": json.dumps({"candidates": [
                          {"u": math.nan, "v": 3.0, "theta": 0.0, "width_px": 20.0, "confidence": 0.9},
                          {"u": 5000.0, "v": -20.0, "theta": 0.0, "width_px": 20.0, "confidence": 0.9}]}).encode()}
            if behaviour == "slow":
                time.sleep(2.0)
            if behaviour == "drop":
                self.send_response(200)
                self.send_header("Content-Length", "1000")
                self.end_headers()
                self.wfile.write(b'{"candidates": [')
                self.wfile.flush()
                self.connection.close()
                return
            if behaviour == "error":
                self.send_response(500)
                body = b'{"error": "CUDA out of memory"}'
            else:
                self.send_response(200)
                body = bodies.get(behaviour, b'{"candidates": []}')
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

    return HTTPServer(("127.0.0.1", 0), Handler)


def test_the_request_carries_the_observation_and_the_jaws_exactly():
    observation = _observation()
    decoded, jaws, seed = decode_request(encode_request(observation, JAWS, 42))
    assert np.array_equal(decoded.rgb, observation.rgb) and np.array_equal(decoded.depth, observation.depth)
    assert decoded.intrinsics == observation.intrinsics and np.array_equal(decoded.camera_pose, observation.camera_pose)
    assert decoded.timestamp == observation.timestamp and jaws == JAWS and seed == 42
    with pytest.raises(PolicyError, match="malformed plan request"):
        decode_request(b"not an archive")


def test_every_representation_arrives_as_its_image_grasp():
    from policies.representations import OAR, Rectangle, Triangle

    expected = [OAR(10.0, 12.0, 30.0, 4.0, 8.0, 0.5, 0.9).to_image_grasp(),
                Triangle(10.0, 12.0, 30.0, 0.5, 8.0, 0.8).to_image_grasp(),
                Rectangle(10.0, 12.0, 30.0, 6.0, 0.5, 0.7).to_image_grasp()]
    rows = [{"representation": "oar", "x": 10, "y": 12, "w": 30, "d1": 4, "d2": 8, "theta": 0.5, "confidence": 0.9},
            {"representation": "triangle", "x": 10, "y": 12, "w": 30, "theta": 0.5, "d": 8, "confidence": 0.8},
            {"representation": "rectangle", "x": 10, "y": 12, "w": 30, "h": 6, "theta": 0.5, "confidence": 0.7}]

    class Handler(BaseHTTPRequestHandler):
        def log_message(self, *args) -> None:
            pass

        def do_POST(self) -> None:
            self.rfile.read(int(self.headers["Content-Length"]))
            body = json.dumps({"candidates": rows}).encode()
            self.send_response(200)
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

    with _Serving(HTTPServer(("127.0.0.1", 0), Handler)) as serving:
        assert RemotePolicy(serving.url).plan(_observation(), JAWS) == expected


@pytest.mark.parametrize(("behaviour", "message"), [
    ("malformed", "not JSON"), ("no list", 'no list "candidates"'), ("unknown kind", "unknown representation"),
    ("missing field", "field 'y' is missing"), ("bad flag", "'plans_again' is 'yes', not true or false"),
    ("bad steps", "'defers_shallow_grasps' is 2.5, not a whole number of depth steps"),
    ("slow", "did not answer within 0.5 s"),
    ("drop", "dropped the connection mid-reply"), ("error", "answered 500: CUDA out of memory"),
])
def test_a_fault_on_the_wire_is_a_policy_error_that_says_what_happened(behaviour, message):
    with _Serving(_faulty(behaviour)) as serving, pytest.raises(PolicyError, match=message):
        RemotePolicy(serving.url, timeout_s=0.5).plan(_observation(), JAWS)


def test_out_of_range_candidates_are_passed_on_for_the_trial_to_refuse():
    with _Serving(_faulty("out of range")) as serving:
        candidates = RemotePolicy(serving.url).plan(_observation(), JAWS)
    assert math.isnan(candidates[0].u) and candidates[1].u == 5000.0


def test_no_server_says_how_to_start_one():
    with HTTPServer(("127.0.0.1", 0), BaseHTTPRequestHandler) as unused:
        port = unused.server_port
    with pytest.raises(PolicyError, match=r"no policy server at .*serve-policy"):
        RemotePolicy(f"http://127.0.0.1:{port}", timeout_s=2).plan(_observation(), JAWS)


def test_a_served_policy_plans_what_it_plans_in_process():
    observation = _observation()
    with _Serving(make_server(HeuristicPolicy(min_pixels=5), port=0)) as serving:
        remote = RemotePolicy(serving.url).plan(observation, JAWS)
        assert RemotePolicy(serving.url).info()["name"] == "heuristic"
    assert remote == HeuristicPolicy(min_pixels=5).plan(observation, JAWS)


class _AskedAgain(Policy):
    """One candidate planned and one more when asked again, deferring shallow grasps for the parallel jaw
    only; it notes whether it was asked again about the very observation it planned from."""

    name = "asked-again"

    def __init__(self) -> None:
        self.planned: Observation | None = None
        self.asked_about_the_planned: list[bool] = []

    def plan(self, observation, jaws, ground_truth=None):
        self.planned = observation
        return [ImageGrasp(10.0, 12.0, 0.5, 20.0, None, 0.9)]

    def plan_again(self, observation, jaws):
        self.asked_about_the_planned.append(observation is self.planned)
        return [ImageGrasp(30.0, 20.0, 2.0, 25.0, (4.0, 6.0), 0.7)]

    def defers_shallow_grasps(self, jaws):
        return 10 if jaws.hand == "parallel" else 0  # depth steps, as AFFGA-Net's card may say


def test_a_served_policy_is_asked_again_and_defers_as_it_does_in_process():
    served, local, observation = _AskedAgain(), _AskedAgain(), _observation()
    three_finger = JawGeometry(d1=0.02, d2=0.08, jaw_thickness=0.02, max_opening=0.1, reach_below_tcp=0.02,
                               hand="three-finger")
    with _Serving(make_server(served, port=0)) as serving:
        remote = RemotePolicy(serving.url)
        for jaws in (JAWS, three_finger):
            assert remote.plan(observation, jaws) == local.plan(observation, jaws)
            assert remote.defers_shallow_grasps(jaws) == local.defers_shallow_grasps(jaws)
            assert remote.plan_again(observation, jaws) == local.plan_again(observation, jaws)
        assert served.asked_about_the_planned == [True, True]
        remote.plan(observation, JAWS)
        remote.plan_again(_observation(), JAWS)  # equal arrays, but another step's: decoded anew
        assert served.asked_about_the_planned[-1] is False
        remote.reset(np.random.default_rng(1))
        assert not remote.defers_shallow_grasps(JAWS) and remote.plan_again(observation, JAWS) == []


def test_a_server_that_does_not_offer_plan_again_is_never_asked():
    with _Serving(_faulty("out of range")) as serving:  # it answers every POST with two candidates
        remote = RemotePolicy(serving.url)
        assert len(remote.plan(_observation(), JAWS)) == 2
        assert remote.plan_again(_observation(), JAWS) == [] and not remote.defers_shallow_grasps(JAWS)
    with _Serving(make_server(HeuristicPolicy(min_pixels=5), port=0)) as serving:  # a policy without plan_again
        request = urllib.request.Request(f"{serving.url}/plan", data=encode_request(_observation(), JAWS, 0),
                                         method="POST")
        with urllib.request.urlopen(request) as response:
            assert decode_answer(response.read()).plans_again is False


def test_a_privileged_policy_is_not_served():
    from policies.oracle import OraclePolicy

    with pytest.raises(Exception, match="privileged"):
        make_server(OraclePolicy(), port=0)


def _smoke(policy: str, out: Path, options=(), on_row=None, protocol_name: str = "smoke",
           attempts: int = 6) -> pd.DataFrame:
    from harness.trials import protocols
    from harness.trials.runner import TIMING_COLUMNS, SetSpec, run_set

    protocol = protocols.load(protocol_name, {"max_attempts": str(attempts)})
    spec = SetSpec(protocol, policy, "three-finger", "known", 0, run_id="remote", policy_options=tuple(options))
    (out / "sets").mkdir(parents=True)
    path = run_set(spec, out, on_row=on_row)
    return pd.read_csv(path, dtype=str, keep_default_na=False).drop(columns=[*TIMING_COLUMNS, "policy"])


@pytest.mark.slow
def test_a_remote_heuristic_writes_the_rows_of_the_heuristic_in_process(tmp_path):
    local = _smoke("heuristic", tmp_path / "local")
    with _Serving(make_server(HeuristicPolicy(), port=0)) as serving:
        remote = _smoke("remote", tmp_path / "remote", [("url", serving.url)])
    pd.testing.assert_frame_equal(remote.drop(columns=["set_id"]), local.drop(columns=["set_id"]))


@pytest.mark.slow
def test_a_served_network_writes_the_rows_of_the_network_in_process(tmp_path):
    """AFFGA-Net with three fingers defers shallow grasps (its card's ``deeper``): in this pile it does at the
    first step, so the served network matches only if the answer carries that."""
    from policies.registry import make_policy

    local = _smoke("affga", tmp_path / "local", protocol_name="clutter10", attempts=3)
    with _Serving(make_server(make_policy("affga"), port=0)) as serving:
        remote = _smoke("remote", tmp_path / "remote", [("url", serving.url)], protocol_name="clutter10", attempts=3)
    pd.testing.assert_frame_equal(remote.drop(columns=["set_id"]), local.drop(columns=["set_id"]))


@pytest.mark.slow
def test_a_server_that_goes_away_costs_a_recorded_step_and_is_used_again_once_restarted(tmp_path):
    serving = _Serving(make_server(HeuristicPolicy(), port=0)).__enter__()
    port = serving.server.server_port

    def on_row(row: dict) -> None:
        nonlocal serving
        if int(row["attempt"]) == 2:
            serving.__exit__()
        if int(row["attempt"]) == 3:
            serving = _Serving(make_server(HeuristicPolicy(), port=port)).__enter__()

    try:
        rows = _smoke("remote", tmp_path / "run", [("url", f"http://127.0.0.1:{port}")], on_row)
    finally:
        serving.__exit__()
    assert rows["outcome"].iloc[2] == "policy_error" and "no policy server" in rows["detail"].iloc[2]
    assert "policy_error" not in rows["outcome"].iloc[3:].tolist()


@pytest.mark.slow
def test_the_example_server_in_an_environment_without_the_harness_runs_smoke(tmp_path):
    env_dir = tmp_path / "outside"
    venv.create(env_dir, with_pip=True)
    python = env_dir / "bin" / "python"
    subprocess.run([python, "-m", "pip", "install", "--quiet", "numpy"], check=True, timeout=600)
    probe = subprocess.run([python, "-c", "import harness"], capture_output=True, cwd=tmp_path)
    assert probe.returncode != 0, "the outside environment must not have the harness"
    with HTTPServer(("127.0.0.1", 0), BaseHTTPRequestHandler) as unused:
        port = unused.server_port
    server = subprocess.Popen([python, REPO / "examples" / "remote_policy_server.py", str(port)],
                              env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"}, cwd=tmp_path)
    try:
        for _ in range(100):
            try:
                RemotePolicy(f"http://127.0.0.1:{port}", timeout_s=5).plan(_observation(), JAWS)
                break
            except PolicyError:
                time.sleep(0.1)
        rows = _smoke("remote", tmp_path / "run", [("url", f"http://127.0.0.1:{port}")])
    finally:
        server.terminate()
        server.wait(10)
    assert len(rows) > 0 and "policy_error" not in rows["outcome"].tolist(), rows["detail"].tolist()
