"""Tests of the embree RGB-D renderer against a brute-force intersector and known geometry."""

import dataclasses

import numpy as np
import pytest

from rnr_viz.geometry.camera import Intrinsics, camera_rays, depth_to_points
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.scene.renderer import Renderer, RenderOutput, face_shade
from rnr_viz.scene.types import SceneMesh

K_SMALL = Intrinsics.from_hfov(12, 16, 90.0)


def _brute_force(tri: np.ndarray, origins: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closest hit (t, face id; inf / -1 on a miss) of every ray with every triangle (Moller-Trumbore, float64)."""
    p0, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]  # (F, 3)
    pvec = np.cross(dirs[:, None], e2[None])  # (N, F, 3)
    det = np.einsum("nfk,fk->nf", pvec, e1)
    ok = np.abs(det) > 1e-12
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = origins[:, None] - p0[None]
    u = np.einsum("nfk,nfk->nf", s, pvec) * inv
    q = np.cross(s, e1[None])
    v = np.einsum("nk,nfk->nf", dirs, q) * inv
    t = np.einsum("fk,nfk->nf", e2, q) * inv
    hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9)
    t = np.where(hit, t, np.inf)
    face = t.argmin(1)
    t_min = t[np.arange(len(t)), face]
    return t_min, np.where(np.isfinite(t_min), face, -1)


def _oracle(mesh: SceneMesh, K: Intrinsics, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """z-depth and face id per pixel from the brute-force intersector (rays have z = 1 in the camera frame)."""
    dirs = camera_rays(K).reshape(-1, 3) @ T[:3, :3].T
    origins = np.broadcast_to(T[:3, 3], dirs.shape)
    t, face = _brute_force(mesh.vertices.astype(np.float64)[mesh.faces], origins, dirs)
    return np.where(face >= 0, t, 0.0).reshape(K.hw), face.reshape(K.hw)


def test_brute_force_oracle_on_one_triangle() -> None:
    tri = np.array([[[0.0, 0.0, 2.0], [1.0, 0.0, 2.0], [0.0, 1.0, 2.0]]])
    t, face = _brute_force(tri, np.zeros((2, 3)), np.array([[0.2, 0.2, 1.0], [0.8, 0.8, 1.0]]))
    assert t[0] == pytest.approx(2.0) and face[0] == 0 and face[1] == -1 and np.isinf(t[1])


@pytest.mark.parametrize("pose", [Pose2D(2.1, 4.2, 0.37), Pose2D(3.3, 2.6, 2.2), Pose2D(1.3, 3.1, -0.9)])
def test_matches_brute_force(box_room: SceneMesh, pose: Pose2D) -> None:
    T = pose.camera_matrix()
    out = Renderer(box_room, K_SMALL).render(T)
    depth, face = _oracle(box_room, K_SMALL, T)
    assert (face >= 0).all()
    # ties on a shared edge may pick either triangle: allow a tiny fraction of differing ids
    assert np.mean(out.face_id != face) <= 0.02
    np.testing.assert_allclose(out.depth, depth, atol=1e-4)


def test_depth_of_a_wall_and_unprojection(box_room: SceneMesh) -> None:
    K = Intrinsics.from_hfov(33, 33, 90.0)  # odd size: the centre pixel lies on the optical axis
    pose = Pose2D(2.9, 1.7, 0.0)  # looks along -Z at the wall z = 0, 1.7 m away
    T = pose.camera_matrix()
    out = Renderer(box_room, K).render(T)
    assert out.depth[16, 16] == pytest.approx(1.7, abs=1e-5)
    wall = np.isin(out.face_id, [8, 9])  # the room's -Z wall (boxroom quad order: bottom, top, -X, +X, -Z, +Z)
    assert wall.mean() > 0.5
    np.testing.assert_allclose(out.depth[wall], 1.7, atol=1e-5)
    p_cam = depth_to_points(K, out.depth)[wall]
    p_world = p_cam @ T[:3, :3].T + T[:3, 3]
    np.testing.assert_allclose(p_world[:, 2], 0.0, atol=1e-5)
    assert p_world[:, 0].min() >= -1e-5 and p_world[:, 0].max() <= 4.0 + 1e-5


def test_output_types_shapes_and_antialias(box_room: SceneMesh) -> None:
    K = Intrinsics.from_hfov(24, 32, 90.0)
    T = Pose2D(2.1, 4.2, 0.37).camera_matrix()
    base = Renderer(box_room, K)
    plain = base.render(T)
    assert isinstance(plain, RenderOutput)
    assert plain.rgb.shape == (24, 32, 3) and plain.rgb.dtype == np.uint8
    assert plain.depth.shape == (24, 32) and plain.depth.dtype == np.float32
    assert plain.face_id.shape == (24, 32) and plain.face_id.dtype == np.int32
    for k in (2, 3):
        aa = base.with_intrinsics(K, antialias=k).render(T)
        assert aa.rgb.shape == (24, 32, 3) and aa.rgb.dtype == np.uint8
        np.testing.assert_allclose(aa.depth, plain.depth, atol=1e-5)  # depth of the pixel-centre ray
        assert np.mean(aa.face_id != plain.face_id) <= 0.02
        assert np.abs(aa.rgb.astype(int) - plain.rgb).mean() < 40  # a blurred version of the same view
    bigger = base.with_intrinsics(Intrinsics.from_hfov(48, 64, 90.0))
    assert bigger._shared is base._shared  # the Embree scene is shared, not rebuilt
    big = bigger.render(T)
    assert big.rgb.shape == (48, 64, 3)
    np.testing.assert_allclose(big.depth[::2, ::2].mean(), plain.depth.mean(), rtol=0.05)


def test_misses_and_depth_clipping(box_room: SceneMesh) -> None:
    K = Intrinsics.from_hfov(8, 8, 90.0)
    outside = Pose2D(2.0, 7.0, np.pi).camera_matrix()  # behind the +Z wall, looking away from the room
    out = Renderer(box_room, K).render(outside)
    assert (out.face_id == -1).all() and (out.depth == 0).all() and (out.rgb == 0).all()
    clipped = Renderer(box_room, K, max_depth=2.0).render(Pose2D(2.5, 4.5, 0.0).camera_matrix())
    assert (clipped.face_id >= 0).all()
    assert clipped.depth.max() == pytest.approx(2.0) and (clipped.depth > 0).all()


def test_render_rays_barycentrics(box_room: SceneMesh) -> None:
    r = Renderer(box_room, K_SMALL)
    origins = np.array([[2.0, 1.0, 2.5], [2.0, 1.0, 2.5], [2.0, 9.0, 2.5]])
    dirs = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -2.0], [0.0, 1.0, 0.0]])
    t, face, u, v = r.render_rays(origins, dirs)
    assert t.dtype == np.float32 and face.dtype == np.int32
    assert t[0] == pytest.approx(1.0) and face[0] in (0, 1)  # floor
    assert t[1] == pytest.approx(1.25) and face[1] in (8, 9)  # |dir| = 2: t is in units of |dir|
    assert np.isinf(t[2]) and face[2] == -1
    tri = box_room.vertices[box_room.faces[face[:2]]]
    hit = (1 - u[:2, None] - v[:2, None]) * tri[:, 0] + u[:2, None] * tri[:, 1] + v[:2, None] * tri[:, 2]
    np.testing.assert_allclose(hit, origins[:2] + t[:2, None] * dirs[:2], atol=1e-5)


def _quad_scene(texture: np.ndarray) -> SceneMesh:
    """A 2 m x 2 m wall at z = 0 (x, y in [0, 2]) with UVs (x / 2, y / 2), facing +Z."""
    v = np.array([[0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0]], np.float32)
    f = np.array([[0, 1, 2], [0, 2, 3]], np.int32)
    uv = (v[f][..., :2] / 2.0).astype(np.float32)
    return SceneMesh(v, f, uv, np.zeros(2, np.int32), np.ones((2, 3), np.float32), texture[None])


@pytest.mark.parametrize("texture_filter", ["nearest", "bilinear"])
def test_texture_orientation_v_up(texture_filter: str) -> None:
    tex = np.zeros((8, 8, 3), np.uint8)
    tex[:4] = (255, 0, 0)  # top half of the image red
    tex[4:] = (0, 0, 255)
    cam = np.eye(4)
    cam[:3, :3] = np.diag([1.0, -1.0, -1.0])  # OpenCV camera looking along world -Z, image up = world +Y
    cam[:3, 3] = (1.0, 1.0, 1.0)
    out = Renderer(_quad_scene(tex), Intrinsics.from_hfov(16, 16, 60.0), texture_filter=texture_filter).render(cam)
    assert (out.face_id >= 0).all()
    top, bottom = out.rgb[2].astype(int), out.rgb[-3].astype(int)
    assert (top[:, 0] > 100).all() and (top[:, 2] < 50).all()  # v up: the image's top is at the wall's top
    assert (bottom[:, 2] > 100).all() and (bottom[:, 0] < 50).all()


def test_shade_is_view_independent_and_sign_free(box_room: SceneMesh) -> None:
    shade = face_shade(box_room.vertices, box_room.faces)
    assert shade.shape == (box_room.num_faces,) and (shade > 0.4).all() and (shade <= 1.0).all()
    flipped = face_shade(box_room.vertices, box_room.faces[:, ::-1])
    n = np.cross(*(box_room.vertices[box_room.faces[:, i]] - box_room.vertices[box_room.faces[:, 0]] for i in (1, 2)))
    vertical = np.abs(n[:, 1]) < 1e-6
    np.testing.assert_allclose(flipped[vertical], shade[vertical])  # walls lit the same whatever their winding
    plain = dataclasses.replace(box_room, face_texture=np.full(box_room.num_faces, -1, np.int32))
    r = Renderer(plain, Intrinsics.from_hfov(8, 8, 90.0))
    expected = np.round(plain.face_color * shade[:, None] * 255.0)
    for pose in (Pose2D(2.0, 4.0, 0.0), Pose2D(2.0, 2.5, 0.3), Pose2D(3.0, 4.5, -0.4)):  # no headlight
        out = r.render(pose.camera_matrix())
        np.testing.assert_array_equal(out.rgb, expected[out.face_id].astype(np.uint8))


def test_bad_inputs(box_room: SceneMesh) -> None:
    with pytest.raises(ValueError, match="antialias"):
        Renderer(box_room, K_SMALL, antialias=0)
    with pytest.raises(ValueError, match="T_world_cam"):
        Renderer(box_room, K_SMALL).render(np.eye(3))
    with pytest.raises(ValueError, match="\\(N, 3\\)"):
        Renderer(box_room, K_SMALL).render_rays(np.zeros((4, 3)), np.zeros((3, 3)))
