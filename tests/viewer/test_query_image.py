"""Tests of query-image validation: formats, RGB-D encodings, conversions and clear errors."""

import io

import numpy as np
import pytest
from PIL import Image

from rnr_viz.viewer.query_image import (
    QueryImageError, decode_depth_png, decode_query, encode_png, with_depth,
)


def _jpeg(arr: np.ndarray) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(arr).save(buf, format="JPEG")
    return buf.getvalue()


def test_rgb_png_at_size_has_no_notices() -> None:
    rgb = np.random.default_rng(0).integers(0, 255, (128, 128, 3), dtype=np.uint8)
    q = decode_query("a.png", encode_png(rgb))
    np.testing.assert_array_equal(q.rgb, rgb)
    assert q.depth is None and q.notices == ()


def test_rgba_alpha_is_depth_and_constant_alpha_is_not() -> None:
    rgb = np.full((128, 128, 3), 100, np.uint8)
    alpha = np.tile(np.linspace(0, 255, 128).astype(np.uint8), (128, 1))
    q = decode_query("d.png", encode_png(np.concatenate([rgb, alpha[..., None]], -1)))
    assert q.depth is not None and q.depth.max() == pytest.approx(10.0) and q.depth[0, 0] == 0.0
    q2 = decode_query("c.png", encode_png(np.concatenate([rgb, np.full((128, 128, 1), 255, np.uint8)], -1)))
    assert q2.depth is None and "constant" in q2.notices[0]


def test_grayscale_odd_aspect_and_huge_are_converted_with_notices() -> None:
    q = decode_query("g.jpg", _jpeg(np.full((100, 300), 50, np.uint8)))
    assert q.rgb.shape == (128, 128, 3) and any("grayscale" in n for n in q.notices)
    assert any("centre-cropped to 100x100" in n for n in q.notices)
    big = decode_query("big.png", encode_png(np.zeros((2100, 2100, 3), np.uint8)))
    assert any("huge image 2100x2100" in n for n in big.notices) and big.rgb.shape == (128, 128, 3)


def test_depth_pair_in_millimetres() -> None:
    q = decode_query("rgb.png", encode_png(np.zeros((64, 64, 3), np.uint8)))
    d = decode_depth_png("x_depth.png", encode_png(np.full((64, 64), 2500, np.uint16)))
    assert d.shape == (128, 128) and d[5, 5] == pytest.approx(2.5)
    assert with_depth(q, d, "x_depth.png").has_depth
    with pytest.raises(QueryImageError, match="16-bit"):
        decode_depth_png("rgb_depth.png", encode_png(np.zeros((8, 8, 3), np.uint8)))


_NOISE_PNG = encode_png(np.random.default_rng(0).integers(0, 255, (64, 64, 3), dtype=np.uint8))
_TRUNCATED = _NOISE_PNG[: len(_NOISE_PNG) // 2]


@pytest.mark.parametrize("content,match", [
    (b"", "empty"), (b"hello world", "not a readable"), (_TRUNCATED, "corrupt"),
])
def test_bad_uploads_raise_clear_errors(content: bytes, match: str) -> None:
    with pytest.raises(QueryImageError, match=match):
        decode_query("bad.png", content)


def test_unsupported_format() -> None:
    buf = io.BytesIO()
    Image.fromarray(np.zeros((8, 8, 3), np.uint8)).save(buf, format="BMP")
    with pytest.raises(QueryImageError, match="BMP images are not supported"):
        decode_query("x.bmp", buf.getvalue())
