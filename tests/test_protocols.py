from __future__ import annotations

import math

import pytest

from harness.trials import protocols
from harness.trials.protocol import ProtocolError
from harness.trials.results import wilson_interval


def test_every_shipped_protocol_loads_with_the_papers_defaults():
    names = protocols.available()
    assert {"single", "clutter5", "clutter10", "household150", "pile5", "packed5", "smoke"} <= set(names)
    clutter = protocols.load("clutter10")
    assert (clutter.objects_per_scene, clutter.successes_per_object, clutter.max_consecutive_failures) == (10, 10, 5)
    assert clutter.confidence_threshold == 0.5 and clutter.jaw_clearance_m == 0.005
    assert clutter.paper_reference["three-finger/known"] == 93.02
    assert protocols.load("household150").attempts_per_object == 10
    assert protocols.load("pile5").max_consecutive_failures == 2


def test_override_changes_one_rule():
    protocol = protocols.load("clutter10",
                              protocols.parse_overrides(["successes_per_object=2", "confidence_threshold=0.3"]))
    assert protocol.successes_per_object == 2 and protocol.confidence_threshold == 0.3
    assert protocol.objects_per_scene == 10


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("kind = 'quota'\nobjects_per_scen = 3\n", "unknown field(s) ['objects_per_scen']"),
        ("objects_per_scene = 'ten'\n", "field 'objects_per_scene' must be int"),
        ("objects_per_scene = 0\n", "field 'objects_per_scene' = 0 is not allowed"),
        ("kind = 'forever'\n", "field 'kind' = 'forever' is not allowed; use one of quota, attempts, clear"),
        ("confidence_threshold = 1.5\n", "field 'confidence_threshold'"),
        ("kind = 'attempts'\nobjects_per_scene = 3\n", "single-object"),
        ("objects_per_scene = [\n", "not valid TOML"),
        ("policy_timeout_s = -1.0\n", "field 'policy_timeout_s'"),
        ("groups = []\n", "field 'groups'"),
    ],
)
def test_malformed_protocol_files_name_the_file_and_the_field(tmp_path, text, message):
    path = tmp_path / "mine.toml"
    path.write_text(text)
    with pytest.raises(ProtocolError) as error:
        protocols.load(str(path))
    assert str(path) in str(error.value) and message in str(error.value)


def test_bad_overrides_and_unknown_protocols_are_explained():
    with pytest.raises(ProtocolError, match="--override colour: no such field"):
        protocols.load("smoke", {"colour": "red"})
    with pytest.raises(ProtocolError, match=r"--override max_attempts.*must be int"):
        protocols.load("smoke", {"max_attempts": "lots"})
    with pytest.raises(ProtocolError, match="write it as field=value"):
        protocols.parse_overrides(["max_attempts"])
    with pytest.raises(ProtocolError, match=r"no protocol 'nope'.*available: .*clutter10"):
        protocols.load("nope")


def test_wilson_interval_against_known_values():
    low, high = wilson_interval(95, 100)
    assert low == pytest.approx(0.8882, abs=1e-3) and high == pytest.approx(0.9785, abs=1e-3)
    low, high = wilson_interval(0, 10)
    assert low == 0.0 and high == pytest.approx(0.2775, abs=1e-3)
    assert all(math.isnan(x) for x in wilson_interval(0, 0))
