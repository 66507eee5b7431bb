from __future__ import annotations

from pathlib import Path

# harness before NumPy, so that the tests hold NumPy's and OpenBLAS's kernels where every run does
# (harness.arithmetic); imported after it, NumPy keeps its CPU's own.
import harness  # noqa: F401

# isort: split
import numpy as np
import pytest
import trimesh


@pytest.fixture(autouse=True)
def user_home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Every test gets an empty user cache, so nothing depends on or touches the real one."""
    home = tmp_path / "harness-home"
    monkeypatch.setenv("GRASP_HARNESS_HOME", str(home))
    return home


@pytest.fixture
def mesh_folder(tmp_path: Path) -> Path:
    """Two small meshes that decompose in well under a second: a box and a cylinder."""
    folder = tmp_path / "meshes"
    folder.mkdir()
    trimesh.creation.box(extents=(0.05, 0.04, 0.03)).export(folder / "box.stl")
    trimesh.creation.cylinder(radius=0.025, height=0.06, sections=24).export(folder / "can.obj")
    return folder


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)


@pytest.fixture(autouse=True)
def physics_only_when_slow(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> None:
    """A test that builds a physics scene must be marked ``slow``, so ``pytest -m "not slow"`` stays fast."""
    if request.node.get_closest_marker("slow") is not None:
        return
    from harness.sim.scene import Scene

    def refuse(*args, **kwargs):
        raise AssertionError(f"{request.node.nodeid} builds a physics scene: mark it @pytest.mark.slow")

    monkeypatch.setattr(Scene, "__init__", refuse)
