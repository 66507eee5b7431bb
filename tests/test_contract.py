"""The policy-facing contract: a policy needs nothing of the harness but ``harness.contract``."""

from __future__ import annotations

import importlib
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

import harness
import policies

REPO = Path(__file__).resolve().parent.parent


def _modules_after(statement: str) -> set[str]:
    code = f"import sys; {statement}; print(' '.join(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True).stdout
    return set(out.split())


@pytest.mark.parametrize("statement", ["import harness.contract", "import policies.registry, policies.oracle"])
def test_the_contract_and_the_policies_import_no_simulator(statement):
    loaded = _modules_after(statement)
    assert not {"mujoco", "dm_control"} & loaded
    assert not any(name.startswith(("harness.sim", "harness.trials", "harness.learning")) for name in loaded)


def test_the_policies_import_of_the_harness_only_its_contract():
    for path in (REPO / "policies").glob("*.py"):
        for line in path.read_text().splitlines():
            if line.lstrip().startswith(("from harness", "import harness")):
                assert line.split()[1].startswith("harness.contract"), f"{path.name}: {line.strip()}"


def test_a_policy_in_another_package_needs_only_the_contract():
    source = (REPO / "tests" / "example_policy" / "example_grasp_policy.py").read_text()
    imports = [line.split()[1] for line in source.splitlines() if line.startswith(("from ", "import "))]
    assert [name for name in imports if name.startswith(("harness", "policies"))] == ["harness.contract"]


def _public_modules() -> list[str]:
    names = []
    for package in (harness, policies):
        for info in pkgutil.walk_packages(package.__path__, package.__name__ + "."):
            if not info.name.endswith("__main__"):
                names.append(info.name)
    return names


@pytest.mark.parametrize("module", _public_modules())
def test_every_public_name_of_every_module_imports(module):
    loaded = importlib.import_module(module)
    public = getattr(loaded, "__all__", [n for n in vars(loaded) if not n.startswith("_")])
    for name in public:
        assert getattr(loaded, name) is not None or name.isupper(), f"{module}.{name}"
