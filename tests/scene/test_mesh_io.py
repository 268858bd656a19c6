"""Tests of scene saving / loading: glb round trip, foreign meshes, up-axis conversion and load errors."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import trimesh

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.scene.mesh_io import SceneLoadError, detect_floor_y, load_scene, save_scene_glb
from rnr_viz.scene.renderer import Renderer
from rnr_viz.scene.types import SceneMesh

ASSETS = Path(__file__).resolve().parents[1] / "data" / "habitat-sim-test-assets"
"""MIT-licensed habitat-sim test meshes, copied into the repo (see their SOURCE.md) so no test skips."""


def test_glb_round_trip(box_room: SceneMesh, tmp_path: Path) -> None:
    meta = {"rooms": [{"name": "kitchen", "polygon": [[0.0, 0.0], [4.0, 5.0]]}], "seed": 7, "ids": np.arange(3)}
    scene = dataclasses.replace(box_room, name="round trip", floor_y=0.0, metadata=meta)
    path = save_scene_glb(scene, tmp_path / "sub" / "room.glb")
    assert path.is_file()
    back = load_scene(path, texture_size=64)
    assert back.vertices.shape == scene.vertices.shape and back.faces.shape == scene.faces.shape
    assert back.textures.shape == scene.textures.shape  # 7 distinct textures, each stored once
    assert back.name == "round trip" and back.floor_y == 0.0
    assert back.metadata == {"rooms": [{"name": "kitchen", "polygon": [[0.0, 0.0], [4.0, 5.0]]}], "seed": 7,
                             "ids": [0, 1, 2]}
    # the same set of (tint, texture content) pairs, exactly
    before = {(tuple(c), scene.textures[t].tobytes()) for c, t in zip(scene.face_color, scene.face_texture)}
    after = {(tuple(c), back.textures[t].tobytes()) for c, t in zip(back.face_color, back.face_texture)}
    assert before == after
    K = Intrinsics.from_hfov(48, 64, 90.0)
    for pose in (Pose2D(2.1, 4.2, 0.37), Pose2D(3.3, 2.6, 2.2)):
        a = Renderer(scene, K).render(pose.camera_matrix())
        b = Renderer(back, K).render(pose.camera_matrix())
        np.testing.assert_allclose(b.depth, a.depth, atol=1e-5)
        assert np.mean(np.abs(a.rgb.astype(int) - b.rgb) > 1) < 0.01  # equal up to texel ties on edges


def test_glb_keeps_world_space_uvs(box_room: SceneMesh, tmp_path: Path) -> None:
    back = load_scene(save_scene_glb(box_room, tmp_path / "r.glb"), texture_size=64)
    assert back.face_uv.max() > 1.5  # UVs are not wrapped into [0, 1] on the way
    corners = lambda m: {tuple(np.round(np.concatenate([m.vertices[f].ravel(), uv.ravel()]), 5))  # noqa: E731
                         for f, uv in zip(m.faces, m.face_uv)}
    assert corners(back) == corners(box_room)


def test_save_rejects_bad_input(box_room: SceneMesh, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=".glb"):
        save_scene_glb(box_room, tmp_path / "room.obj")
    with pytest.raises(TypeError, match="JSON"):
        save_scene_glb(dataclasses.replace(box_room, metadata={"x": object()}), tmp_path / "room.glb")


def _zup_room() -> trimesh.Trimesh:
    """A 4 m x 3 m floor at z = 0 and a 1 m cube on it, Z up, with a colour per vertex."""
    floor = trimesh.Trimesh([[0, 0, 0], [4, 0, 0], [4, 3, 0], [0, 3, 0]], [[0, 1, 2], [0, 2, 3]], process=False)
    cube = trimesh.creation.box(extents=(1, 1, 1))
    cube.apply_translation((1.0, 1.0, 0.5))
    mesh = trimesh.util.concatenate([floor, cube])
    mesh.visual.vertex_colors = np.tile([255, 0, 0, 255], (len(mesh.vertices), 1)).astype(np.uint8)
    mesh.visual.vertex_colors[:4] = (0, 0, 255, 255)  # the floor blue
    return mesh


@pytest.mark.parametrize("suffix", [".ply", ".obj"])
def test_up_axis_z(tmp_path: Path, suffix: str) -> None:
    src = _zup_room()
    path = tmp_path / f"zup{suffix}"
    src.export(path)
    scene = load_scene(path, up_axis="z")
    assert scene.num_faces == len(src.faces)
    assert scene.floor_y == pytest.approx(0.0, abs=1e-6)
    lo, hi = scene.bounds()
    np.testing.assert_allclose(lo, [0.0, 0.0, -3.0], atol=1e-6)  # (x, y, z) -> (x, z, -y)
    np.testing.assert_allclose(hi, [4.0, 1.0, 0.0], atol=1e-6)
    assert scene.name == "zup" and (scene.face_texture == -1).all()
    if suffix == ".ply":  # vertex colours survive: floor faces blue, cube faces red
        np.testing.assert_allclose(scene.face_color[:2], [[0, 0, 1]] * 2)
        np.testing.assert_allclose(scene.face_color[2:], [[1, 0, 0]] * (scene.num_faces - 2))
    with pytest.raises(SceneLoadError, match="no usable floor.*up_axis='z'"):
        load_scene(path)  # read as Y-up, the floor stands vertical


def test_detect_floor_lowest_large_surface() -> None:
    # floor 5 m x 5 m at y = 0.3, a 1 m^2 pit bottom at y = -0.5, a 5 m x 5 m upper storey at y = 3
    def quad(y: float, s: float) -> np.ndarray:
        return np.array([[[0, y, 0], [0, y, s], [s, y, s]], [[0, y, 0], [s, y, s], [s, y, 0]]], np.float32)

    tri = np.concatenate([quad(0.3, 5.0), quad(-0.5, 1.0), quad(3.0, 5.0)])
    v, f = tri.reshape(-1, 3), np.arange(len(tri) * 3).reshape(-1, 3)
    assert detect_floor_y(v, f) == pytest.approx(0.3)
    with pytest.raises(SceneLoadError, match="no usable floor"):
        detect_floor_y(quad(0.0, 1.0).reshape(-1, 3), np.arange(6).reshape(-1, 3))  # 1 m^2 < 2 m^2


def test_load_errors(tmp_path: Path) -> None:
    with pytest.raises(SceneLoadError, match="not found"):
        load_scene(tmp_path / "missing.glb")
    corrupt = tmp_path / "corrupt.glb"
    corrupt.write_bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    with pytest.raises(SceneLoadError, match="corrupt.glb"):
        load_scene(corrupt)
    with pytest.raises(SceneLoadError, match="not a file"):
        load_scene(tmp_path)
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(SceneLoadError, match="unsupported format '.txt'"):
        load_scene(tmp_path / "notes.txt")
    points = tmp_path / "points.ply"
    trimesh.PointCloud(np.random.default_rng(1).uniform(size=(10, 3))).export(points)
    with pytest.raises(SceneLoadError, match="no triangles"):
        load_scene(points)
    with pytest.raises(ValueError, match="up_axis"):
        load_scene(points, up_axis="x")  # type: ignore[arg-type]



def test_habitat_scenes_with_a_floor() -> None:
    stage = load_scene(ASSETS / "stage_floor1.glb")  # 20 m x 20 m uneven floor, mostly at y = 0
    assert stage.num_faces == 2048 and abs(stage.floor_y) < 0.02
    assert np.allclose(stage.face_color, np.array([108, 204, 135]) / 255, atol=1e-6)
    # simple_room.glb is stored Z-up (its 10 m x 10 m floor slab is horizontal only in the Z-up reading)
    room = load_scene(ASSETS / "simple_room.glb", up_axis="z")
    assert room.num_faces == 84 and room.floor_y == pytest.approx(0.145, abs=0.01)
    with pytest.raises(SceneLoadError, match="simple_room.glb has no usable floor"):
        load_scene(ASSETS / "simple_room.glb")
    out = Renderer(room, Intrinsics.from_hfov(16, 16, 90.0)).render(Pose2D(-2.0, -2.0, 0.5).camera_matrix(room.floor_y))
    assert (out.face_id >= 0).mean() > 0.3 and out.rgb.max() > 0



@pytest.mark.parametrize("name", ["chair.glb", "fridge_body.glb"])
def test_habitat_objects_have_no_floor(name: str) -> None:
    for up in ("y", "z"):  # objects smaller than a floor either way up
        with pytest.raises(SceneLoadError, match=f"{name} has no usable floor"):
            load_scene(ASSETS / name, up_axis=up)  # type: ignore[arg-type]
