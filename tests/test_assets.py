from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from harness.contract import AssetError, ObjectSetError
from harness.sim import assets

PAPER_A_MASS_LIMIT_KG = 0.200


def _spec(path: Path) -> assets.ObjectSpec:
    return assets.ObjectSpec(name=path.stem, source=str(path))


def test_second_build_decomposes_nothing_and_changed_parameter_rebuilds(mesh_folder, monkeypatch):
    calls = []
    real = assets.decompose
    monkeypatch.setattr(assets, "decompose", lambda mesh, params: calls.append(params) or real(mesh, params))
    spec = _spec(mesh_folder / "box.stl")

    first, fresh = assets.build_object(spec)
    assert fresh and len(calls) == 1
    second, fresh = assets.build_object(spec)
    assert not fresh and len(calls) == 1
    np.testing.assert_array_equal(first.visual_vertices, second.visual_vertices)

    changed = replace(assets.DEFAULT_PARAMS, threshold=0.2)
    _, fresh = assets.build_object(spec, changed)
    assert fresh and len(calls) == 2


def test_an_objects_own_decomposition_settings_reach_coacd_and_its_key(mesh_folder, monkeypatch):
    calls = []
    real = assets.decompose
    monkeypatch.setattr(assets, "decompose", lambda mesh, params: calls.append(params) or real(mesh, params))
    plain = _spec(mesh_folder / "box.stl")
    finer = replace(plain, decomposition=(("max_hulls", 4), ("threshold", 0.2)))
    assert finer.params() == replace(assets.DEFAULT_PARAMS, threshold=0.2, max_hulls=4)
    assert assets.cache_key(plain, plain.params()) != assets.cache_key(finer, finer.params())
    assets.build_object(plain)
    asset, fresh = assets.build_object(finer)
    assert fresh and calls[-1].threshold == 0.2 and calls[-1].max_hulls == 4
    assert asset.cache_key == assets.cache_key(finer, finer.params())
    assert not assets.build_object(finer)[1]


def test_an_objects_hull_vertex_cap_reaches_the_compiled_hulls_and_not_its_key(mesh_folder):
    import mujoco
    import trimesh

    from harness.sim.physics import PhysicsOptions

    trimesh.creation.icosphere(subdivisions=3, radius=0.03).export(mesh_folder / "ball.stl")
    plain = _spec(mesh_folder / "ball.stl")
    capped = replace(plain, hull_vertices=12)
    assert assets.cache_key(plain, plain.params()) == assets.cache_key(capped, capped.params())

    def hull_vertices(spec: assets.ObjectSpec) -> int:
        asset = assets.load_object(spec)
        model = assets.object_model(asset, PhysicsOptions())
        compiled = mujoco.MjModel.from_xml_string(model.to_xml_string(), model.get_assets())
        graphs = [int(compiled.mesh_graphadr[compiled.mesh(f"hull_{i}").id]) for i in range(len(asset.hulls))]
        return max(int(compiled.mesh_graph[adr]) for adr in graphs)  # a graph starts with its hull's vertex count

    assert hull_vertices(plain) > 12 >= hull_vertices(capped)


@pytest.mark.parametrize(("entry", "message"), [
    ("hull_vertices = 3", r"hull_vertices must be an integer of at least 4 \(a hull needs four vertices\), not 3"),
    ("hull_vertices = 40.5", r"hull_vertices must be an integer of at least 4"),
])
def test_a_bad_hull_vertex_cap_names_the_file_and_object(user_home, entry, message):
    folder = user_home / "sets"
    folder.mkdir(parents=True)
    (folder / "mine.toml").write_text(f'objects = [{{name = "box", source = "procedural:box", {entry}}}]\n')
    with pytest.raises(ObjectSetError, match=rf"mine.toml: object 'box': {message}"):
        assets.load_object_set("mine")


@pytest.mark.parametrize(("table", "message"), [
    ("{ thresh = 0.02 }", r"unknown decomposition setting\(s\) \['thresh'\]; allowed: .*threshold"),
    ("{ max_hulls = 6.5 }", r"decomposition.max_hulls must be an integer, not 6.5"),
    ("{ threshold = 'fine' }", r"decomposition.threshold must be a number, not 'fine'"),
    ("{ threshold = -0.1 }", r"decomposition.threshold must be positive"),
    ("0.02", r"'decomposition' must be a table"),
])
def test_a_bad_decomposition_table_names_the_file_object_and_setting(user_home, table, message):
    folder = user_home / "sets"
    folder.mkdir(parents=True)
    (folder / "mine.toml").write_text(
        f'objects = [{{name = "box", source = "procedural:box", decomposition = {table}}}]\n')
    with pytest.raises(ObjectSetError, match=rf"mine.toml: object 'box': {message}"):
        assets.load_object_set("mine")


def test_changed_mesh_content_rebuilds(mesh_folder, monkeypatch):
    spec = _spec(mesh_folder / "box.stl")
    assets.build_object(spec)
    import trimesh

    trimesh.creation.box(extents=(0.06, 0.04, 0.03)).export(mesh_folder / "box.stl")
    _, fresh = assets.build_object(spec)
    assert fresh


def test_built_object_is_centred_in_metres_with_mass_from_density(mesh_folder):
    asset, _ = assets.build_object(_spec(mesh_folder / "box.stl"))
    np.testing.assert_allclose(asset.extents, [0.05, 0.04, 0.03], atol=1e-6)
    np.testing.assert_allclose(asset.visual_vertices.mean(axis=0), 0.0, atol=1e-6)
    assert asset.mass_kg == pytest.approx(0.05 * 0.04 * 0.03 * assets.DEFAULT_DENSITY_KG_M3, rel=1e-3)
    assert asset.hull_volume == pytest.approx(0.05 * 0.04 * 0.03, rel=1e-3)


@pytest.mark.parametrize("content", [b"", b"solid broken\nfacet normal nonsense\n", b"\x00\x01garbage" * 10])
def test_corrupt_or_empty_mesh_names_the_file_and_leaves_no_cache(tmp_path, user_home, content):
    path = tmp_path / "broken.stl"
    path.write_bytes(content)
    with pytest.raises(AssetError, match=r"broken.stl"):
        assets.build_object(_spec(path))
    assert not list(user_home.rglob("*.npz")) and not list(user_home.rglob("*.tmp*"))


def test_millimetre_mesh_is_refused_with_the_fix(tmp_path):
    import trimesh

    path = tmp_path / "big.stl"
    trimesh.creation.box(extents=(50, 40, 30)).export(path)
    with pytest.raises(AssetError, match=r"--scale 0.001"):
        assets.build_object(_spec(path))
    asset, _ = assets.build_object(replace(_spec(path), scale=0.001))
    np.testing.assert_allclose(asset.extents, [0.05, 0.04, 0.03], atol=1e-6)


def test_import_folder_makes_a_loadable_set_and_reports_broken_files(mesh_folder, capsys):
    from harness.cli import main

    (mesh_folder / "broken.ply").write_bytes(b"ply\nformat nonsense\n")
    assert main(["assets", "import", str(mesh_folder), "--name", "mine"]) == 0
    err = capsys.readouterr().err
    assert "broken" in err
    loaded = assets.load_object_set("mine")
    assert sorted(loaded.names) == ["box", "can"]
    assert "broken" in loaded.excluded
    assert "mine" in assets.set_names()
    assert assets.load_object(loaded.objects[0]).mass_kg > 0


def test_unknown_set_lists_the_available_ones():
    with pytest.raises(ObjectSetError, match=r"no_such_set.*available: .*known"):
        assets.load_object_set("no_such_set")


def test_default_sets_follow_the_papers():
    names = ("known", "unknown", "train", "train_household", "common", "adversarial")
    sizes = {name: len(assets.load_object_set(name).objects) for name in names}
    assert sizes == {"known": 20, "unknown": 12, "train": 25, "train_household": 17, "common": 10, "adversarial": 5}
    known = set(assets.load_object_set("known").names)
    unknown = set(assets.load_object_set("unknown").names)
    train = set(assets.load_object_set("train").names)
    assert known <= train
    assert not train & unknown
    assert not known & unknown


def test_family_is_the_ycb_number_without_its_letter():
    assert assets.family("065-a_cups") == assets.family("065-j_cups") == "065"
    assert assets.family("011_banana") == "011"
    assert assets.family("adv_dented_egg") == "adv_dented_egg"
    assert assets.family("box") == "box"
    assert assets.shared_families(["065-a_cups", "011_banana", "box"], ["065-b_cups", "box", "012_strawberry"]) == [
        "065", "box"]
    assert assets.shared_families(["011_banana"], ["012_strawberry"]) == []


def test_unknown_objects_are_of_no_training_family():
    """Paper A's novel objects: no variant of their YCB family is in any training set."""
    unknown = assets.load_object_set("unknown").names
    for training in ("train", "train_household"):
        assert assets.shared_families(unknown, assets.load_object_set(training).names) == [], training


def test_unknown_holds_every_catalogue_object_that_qualifies():
    """unknown.toml says the catalogue allows 12; this holds it to that."""
    train = assets.load_object_set("train").names
    ycb = [spec.name for spec in assets.catalog().values() if spec.source.startswith("ycb:")]
    qualifying = {name for name in ycb if not assets.shared_families([name], train)}
    assert qualifying == set(assets.load_object_set("unknown").names)


def test_paper_b_training_set_holds_no_family_of_its_test_objects():
    household = assets.load_object_set("train_household").names
    tested = assets.load_object_set("common").names + assets.load_object_set("adversarial").names
    assert assets.shared_families(household, tested) == []
    train = assets.load_object_set("train").names
    assert set(household) == {n for n in train if not assets.shared_families([n], tested)}


def _sibling_set(user_home: Path) -> str:
    """A user set with 063-a_marbles, whose sibling 063-b_marbles is an unknown object."""
    folder = user_home / "sets"
    folder.mkdir(parents=True)
    (folder / "siblings.toml").write_text(
        'objects = ["011_banana", {name = "063-a_marbles", source = "ycb:063-a_marbles"}]\n')
    return "siblings"


def test_training_data_refuses_a_set_sharing_a_family_with_unknown(tmp_path, user_home):
    import json

    from harness.contract import HarnessError
    from harness.learning import dataset

    name = _sibling_set(user_home)
    refused = r"holds unknown objects or their YCB siblings \(families 063: 063-a_marbles\).*--evaluation-only"
    with pytest.raises(HarnessError, match=refused):
        dataset.generate(dataset.DatasetSpec(name, 2, max_objects=2), tmp_path / "d")
    dataset._check_spec(dataset.DatasetSpec(name, 2, max_objects=2, evaluation_only=True))
    sneaky = tmp_path / "sneaky"
    sneaky.mkdir()
    (sneaky / dataset.MANIFEST).write_text(json.dumps({"spec": {"set_name": name}, "purpose": "training"}))
    with pytest.raises(HarnessError, match=r"YCB siblings.*063-a_marbles.*refusing to train"):
        dataset.check_training_data(sneaky)


def test_both_training_sets_are_accepted_for_training_data():
    from harness.learning import dataset

    for name in ("train", "train_household"):
        dataset._check_spec(dataset.DatasetSpec(name, 2))


def test_left_out_objects_have_reasons_and_are_in_no_set():
    excluded = assets.load_object_set("known").excluded
    assert excluded and all(reason.strip() for reason in excluded.values())
    for name in assets.set_names():
        assert not set(assets.load_object_set(name).names) & set(excluded)


def test_shipped_objects_match_the_catalog_so_a_first_run_decomposes_nothing():
    """Every object of the default sets has a shipped decomposition whose key matches its mesh and parameters."""
    for set_name in ("train", "known", "unknown", "common", "adversarial"):
        for spec in assets.load_object_set(set_name).objects:
            shipped = assets.SHIPPED_OBJECTS_DIR / f"{spec.name}.npz"
            assert shipped.exists(), f"{spec.name} is not shipped; run python -m harness assets build"
            assert assets.load_asset(shipped).cache_key == assets.cache_key(spec, spec.params())


def test_paper_a_test_objects_weigh_under_200_g():
    for set_name in ("known", "unknown"):
        for spec in assets.load_object_set(set_name).objects:
            asset = assets.load_asset(assets.SHIPPED_OBJECTS_DIR / f"{spec.name}.npz")
            assert 0 < asset.mass_kg < PAPER_A_MASS_LIMIT_KG, spec.name


def test_adversarial_objects_are_deterministic_watertight_and_concave():
    for name in assets.load_object_set("adversarial").names:
        mesh = assets.adversarial_mesh(name)
        again = assets.adversarial_mesh(name)
        np.testing.assert_array_equal(mesh.vertices, again.vertices)
        assert mesh.is_watertight
        assert mesh.convex_hull.volume > 1.02 * mesh.volume, f"{name} should have dents"


def test_a_procedural_object_keeps_its_key_through_the_last_bits_another_cpu_computes(monkeypatch):
    """numpy's SIMD paths round powers and norms differently from one CPU to the next: the key must not
    follow those bits, or the shipped decompositions go stale on the user's machine. A real change of the
    recipe (a tenth of a millimetre) still changes it."""
    spec = assets.load_object_set("adversarial").objects[0]
    original = assets.adversarial_mesh
    key = assets.cache_key(spec, assets.DEFAULT_PARAMS)

    def scaled(factor: float):
        def mesh(name: str):
            found = original(name)
            found.vertices = found.vertices * factor
            return found
        return mesh

    monkeypatch.setattr(assets, "adversarial_mesh", scaled(1 + 4e-16))
    assert assets.cache_key(spec, assets.DEFAULT_PARAMS) == key
    monkeypatch.setattr(assets, "adversarial_mesh", scaled(1.003))
    assert assets.cache_key(spec, assets.DEFAULT_PARAMS) != key
