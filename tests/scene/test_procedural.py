"""Tests of the procedural apartment generator, its texture bank and the scene splits."""

import numpy as np
import pytest

from rnr_viz.scene import layout as lay
from rnr_viz.scene.navigability import build_nav_grid
from rnr_viz.scene import procedural, splits
from rnr_viz.scene.mesh_io import read_scene_extras, save_scene_glb
from rnr_viz.scene.procedural import GENERATOR_VERSION, ApartmentConfig, generate_apartment
from rnr_viz.scene.splits import SPLITS, _seed_of
from rnr_viz.scene.textures import PHOTOS, TextureBank

SEEDS = (5, 1000)


@pytest.fixture(scope="session")
def bank() -> TextureBank:
    return TextureBank()


@pytest.fixture(scope="session")
def scenes(bank):
    return {s: generate_apartment(s, bank=bank) for s in SEEDS}


def test_deterministic(scenes, bank):
    again = generate_apartment(SEEDS[0], bank=TextureBank())
    a = scenes[SEEDS[0]]
    for name in ("vertices", "faces", "face_uv", "face_texture", "face_color", "textures"):
        np.testing.assert_array_equal(getattr(a, name), getattr(again, name))
    b = scenes[SEEDS[1]]
    assert a.num_faces != b.num_faces or not np.array_equal(a.vertices, b.vertices)


def test_mesh_arrays_consistent(scenes):
    for m in scenes.values():
        F = m.num_faces
        assert m.faces.max() < len(m.vertices) and m.face_uv.shape == (F, 3, 2) and m.face_color.shape == (F, 3)
        assert m.face_texture.max() < len(m.textures) and m.textures.shape[1:] == (256, 256, 3)
        assert m.textures.dtype == np.uint8 and 0.0 <= m.face_color.min() and m.face_color.max() <= 1.0
        assert m.floor_y == 0.0


def test_topology_and_sizes(scenes):
    cfg = ApartmentConfig()
    for m in scenes.values():
        md = m.metadata
        non_hall = [r for r in md["rooms"] if r["type"] != "hall"]
        assert 4 <= len(non_hall) <= 10 and len(md["rooms"]) <= 10
        assert any(r["type"] == "hall" for r in md["rooms"])
        assert all(0.8 <= d["width"] <= 1.0 for d in md["doors"])
        assert 2.5 <= md["ceiling_height"] <= 3.0 and 2.0 <= md["door_height"] <= 2.1
        assert len(md["furniture"]) >= 15
        kinds = {f["kind"] for f in md["furniture"]}
        assert {"sofa", "bed"} <= kinds
        for r in md["rooms"]:
            pics = [p for p in md["pictures"] if p["room"] == r["id"]]
            assert cfg.pictures_per_room[0] <= len(pics) <= cfg.pictures_per_room[1]
        names = [p["image"] for p in md["pictures"]]
        assert len(names) == len(set(names))
        # the walls stop at the ceiling: nothing higher than the ceiling
        assert m.vertices[:, 1].max() <= md["ceiling_height"] + 1e-4


def test_navigability_validation(scenes):
    for m in scenes.values():
        g = build_nav_grid(m, keep_largest=False)
        counts = np.bincount(g.component.ravel())[1:]
        assert counts.max() / counts.sum() >= 0.9
        main = int(counts.argmax()) + 1
        area = counts.max() * g.res**2
        assert 60.0 <= area <= 250.0
        for d in m.metadata["doors"]:
            rc = g.world_to_cell(np.asarray(d["center"]))
            assert g.component[rc[0], rc[1]] == main, d


def test_doors_join_two_rooms(scenes):
    for m in scenes.values():
        md = m.metadata
        rooms = [lay.Room(r["id"], r["type"], r["name"], tuple(r["rect"])) for r in md["rooms"]]
        for d in md["doors"]:
            door = lay.Door(tuple(d["center"]), d["width"], d["axis"], tuple(d["rooms"]))
            got = {lay.room_at(rooms, p, md["wall_thickness"]) for p in lay.door_sides(door, md["wall_thickness"])}
            assert got == set(d["rooms"])


def test_metadata_json(scenes):
    import json

    md = json.loads(json.dumps(scenes[SEEDS[0]].metadata))
    assert md["seed"] == SEEDS[0] and md["attempts"][-1]["ok"]
    assert md["stats"]["num_triangles"] == scenes[SEEDS[0]].num_faces


def test_texture_bank(bank):
    tex = bank.texture("planks_0")
    assert tex.shape == (256, 256, 3) and tex.dtype == np.uint8
    # mid-frequency content without per-texel noise: neighbour differences are small next to the overall spread
    g = tex.astype(float).mean(-1)
    assert g.std() > 5.0
    assert np.median(np.abs(np.diff(g, axis=1))) < 0.5 * g.std()
    assert np.array_equal(TextureBank().texture("damask_1"), bank.texture("damask_1"))
    with pytest.raises(KeyError):
        bank.texture("nope_0")
    pic = bank.picture(sorted(PHOTOS)[0], 128, 1.33)
    assert pic.shape == (128, 128, 3)


def test_bad_input():
    with pytest.raises(ValueError):
        generate_apartment(-1)
    with pytest.raises(ValueError):
        TextureBank(size=100)
    with pytest.raises(ValueError):
        _seed_of("train", 99999)


def test_splits_disjoint():
    sets = [set(r) for r in SPLITS.values()]
    assert len(SPLITS["train"]) >= 60 and len(SPLITS["val"]) >= 10 and len(SPLITS["test"]) >= 10
    assert not (sets[0] & sets[1] or sets[0] & sets[2] or sets[1] & sets[2])
    assert _seed_of("val", 0) == 2000 and _seed_of("val", 2003) == 2003


def test_generator_fingerprint(scenes):
    """Seed 5 as generator version 1 builds it. If this fails after a change to the generator, the cached scenes,
    episode files and training trajectories of the old geometry no longer match: bump ``GENERATOR_VERSION`` (caches
    are then regenerated), regenerate the episode files, and update these numbers."""
    m = scenes[5]
    assert m.metadata["generator_version"] == GENERATOR_VERSION == 1
    fingerprint = (m.num_faces, int(build_nav_grid(m).navigable.sum()), m.metadata["stats"]["num_furniture"],
                   tuple(np.round(m.vertices.max(0), 2)))
    assert fingerprint == (8156, 43525, 38, (15.29, 2.72, 10.7))


def _fake_generate(calls: list):
    """Stand-in for ``splits._generate``: a small scene tagged like a generated one (no apartment built)."""
    from rnr_viz.scene.boxroom import make_box_room

    def gen(seed, path, bank=None):
        calls.append(seed)
        mesh = make_box_room()
        mesh.metadata = {"seed": seed, "generator_version": procedural.GENERATOR_VERSION}
        save_scene_glb(mesh, path)
        return {}

    return gen


def test_scene_path_regenerates_stale_files(tmp_path, monkeypatch):
    calls: list[int] = []
    monkeypatch.setattr(splits, "_generate", _fake_generate(calls))
    path = splits.scene_path("test", 3000, tmp_path)
    assert calls == [3000] and path == tmp_path / "test" / "apt_3000.glb"
    assert read_scene_extras(path)["metadata"]["generator_version"] == GENERATOR_VERSION
    assert splits.stale_reason(path, 3000) is None
    splits.scene_path("test", 3000, tmp_path)
    assert calls == [3000]  # current: reused

    monkeypatch.setattr(procedural, "GENERATOR_VERSION", GENERATOR_VERSION + 1)
    assert "generator version 1 (current: 2)" in splits.stale_reason(path, 3000)
    splits.scene_path("test", 3000, tmp_path)
    assert calls == [3000, 3000] and splits.stale_reason(path, 3000) is None

    assert "seed" in splits.stale_reason(path, 3001)
    path.write_bytes(b"not a glb")  # e.g. an interrupted copy
    assert read_scene_extras(path) is None
    assert "not a scene file" in splits.stale_reason(path, 3000)
    splits.scene_path("test", 3000, tmp_path)
    assert calls == [3000, 3000, 3000]
