"""Query images uploaded to the viewer: decode, validate and bring to the model's input (paper Sec. 4.1's I_trg).

Accepted uploads (PNG or JPEG):

* **RGB** (or grayscale, palette, RGBA with a constant alpha): colour only. Localization needs depth, so such a query
  can be shown and compared but not localized.
* **RGB-D as one 4-channel PNG**: R, G, B and depth in the 4th (alpha) channel, 8 bit, ``depth_m = A / 255 *
  DEPTH_SCALE_8BIT_M`` (10 m); 0 = invalid.
* **RGB + depth pair**: upload the RGB image, then a single-channel **16-bit PNG** whose name contains ``depth``,
  in millimetres (``depth_m = value / 1000``; 0 = invalid). The pair is matched to the last RGB upload.

Every image is centre-cropped to a square (with a notice when the aspect ratio is not 1) and resized to the
observation size (area filter for colour, nearest for depth). Larger than :data:`MAX_SIDE` pixels per side gets a
"huge image" notice; more than :data:`MAX_PIXELS` pixels, corrupt data and non-images raise
:class:`QueryImageError` with a message for the notification.
"""

import io
import warnings
from dataclasses import dataclass

import numpy as np
from jaxtyping import Float, UInt8
from PIL import Image, UnidentifiedImageError

from rnr_viz.conventions import IMAGE_HW, MAX_DEPTH

DEPTH_SCALE_8BIT_M: float = MAX_DEPTH
"""Depth of alpha value 255 in a 4-channel RGB-D PNG, metres."""
DEPTH_MM_PER_M: float = 1000.0
"""16-bit depth PNG units per metre."""
MAX_SIDE: int = 2048
"""Above this many pixels per side an upload gets a "huge image" notice (it is downscaled anyway)."""
MAX_PIXELS: int = 40_000_000
"""Uploads with more pixels are refused (decompression-bomb guard)."""
ASPECT_TOLERANCE: float = 0.02
"""|W/H - 1| above this is reported as centre-cropped."""


class QueryImageError(ValueError):
    """An upload cannot be used as a query image (message suitable for the user)."""


@dataclass(frozen=True)
class QueryImage:
    """A validated query: RGB and optional z-depth at the observation size, plus what was done to it."""

    name: str
    rgb: UInt8[np.ndarray, "H W 3"]
    depth: Float[np.ndarray, "H W"] | None
    """z-depth in metres (0 invalid), or None for an RGB-only query."""
    notices: tuple[str, ...] = ()
    """Human-readable notes (converted, cropped, downscaled)."""

    @property
    def has_depth(self) -> bool:
        return self.depth is not None


def _open(name: str, content: bytes) -> Image.Image:
    if not content:
        raise QueryImageError(f"{name}: the file is empty")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            img = Image.open(io.BytesIO(content))
            if img.format not in ("PNG", "JPEG"):
                raise QueryImageError(f"{name}: {img.format} images are not supported; upload a PNG or JPEG")
            if img.width * img.height > MAX_PIXELS:
                raise QueryImageError(f"{name}: {img.width}x{img.height} is too large (over {MAX_PIXELS // 10**6} MP)")
            img.load()
    except QueryImageError:
        raise
    except (UnidentifiedImageError, Image.DecompressionBombError, Image.DecompressionBombWarning) as e:
        raise QueryImageError(f"{name}: not a readable PNG or JPEG image ({e})") from e
    except (OSError, SyntaxError, ValueError) as e:
        raise QueryImageError(f"{name}: the image data is corrupt or truncated ({e})") from e
    return img


def _crop_square(img: Image.Image, notices: list[str]) -> Image.Image:
    w, h = img.size
    if abs(w / h - 1.0) > ASPECT_TOLERANCE:
        s = min(w, h)
        left, top = (w - s) // 2, (h - s) // 2
        notices.append(f"aspect {w}x{h} is not square: centre-cropped to {s}x{s}")
        return img.crop((left, top, left + s, top + s))
    return img


def _resize_notes(img: Image.Image, hw: tuple[int, int], notices: list[str]) -> None:
    w, h = img.size
    if max(w, h) > MAX_SIDE:
        notices.append(f"huge image {w}x{h}: downscaled to {hw[1]}x{hw[0]}")
    elif (h, w) != hw:
        notices.append(f"resized from {w}x{h} to {hw[1]}x{hw[0]}")


def decode_query(name: str, content: bytes, hw: tuple[int, int] = IMAGE_HW) -> QueryImage:
    """Decode an RGB or 4-channel RGB-D upload (formats in the module docstring).

    Raises:
        QueryImageError: non-image, unsupported format, corrupt data or too many pixels.
    """
    img = _open(name, content)
    notices: list[str] = []
    depth_channel = None
    if img.mode in ("RGBA", "LA", "PA") or (img.mode == "P" and "transparency" in img.info):
        rgba = img.convert("RGBA")
        alpha = np.asarray(rgba)[..., 3]
        if alpha.min() == alpha.max():
            notices.append("alpha channel is constant: read as RGB without depth")
        else:
            depth_channel = Image.fromarray(alpha)
            notices.append(f"4th channel read as depth (A / 255 * {DEPTH_SCALE_8BIT_M:g} m)")
        img = rgba.convert("RGB")
    elif img.mode != "RGB":
        if img.mode in ("L", "1", "I", "I;16", "F"):
            notices.append(f"grayscale ({img.mode}) converted to RGB")
        else:
            notices.append(f"{img.mode} converted to RGB")
        img = img.convert("L").convert("RGB") if img.mode in ("I", "I;16", "F") else img.convert("RGB")
    _resize_notes(img, hw, notices)
    img = _crop_square(img, notices)
    rgb = np.asarray(img.resize((hw[1], hw[0]), Image.Resampling.BOX), dtype=np.uint8)
    depth = None
    if depth_channel is not None:
        d8 = np.asarray(_crop_square(depth_channel, []).resize((hw[1], hw[0]), Image.Resampling.NEAREST))
        depth = d8.astype(np.float32) * (DEPTH_SCALE_8BIT_M / 255.0)
    return QueryImage(name, rgb, depth, tuple(notices))


def decode_depth_png(name: str, content: bytes, hw: tuple[int, int] = IMAGE_HW) -> Float[np.ndarray, "H W"]:
    """A single-channel 16-bit depth PNG in millimetres to z-depth in metres at ``hw`` (centre-cropped, nearest).

    Raises:
        QueryImageError: not a PNG, or not a single-channel 16-bit image.
    """
    img = _open(name, content)
    if img.format != "PNG" or img.mode not in ("I;16", "I;16B", "I"):
        raise QueryImageError(f"{name}: a depth image must be a single-channel 16-bit PNG in millimetres, "
                              f"got {img.format} mode {img.mode}")
    img = _crop_square(img, [])
    d = np.asarray(img.resize((hw[1], hw[0]), Image.Resampling.NEAREST)).astype(np.float32) / DEPTH_MM_PER_M
    return np.clip(d, 0.0, MAX_DEPTH)


def with_depth(query: QueryImage, depth: Float[np.ndarray, "H W"], depth_name: str) -> QueryImage:
    """The query with a depth image from a separate upload."""
    if depth.shape != query.rgb.shape[:2]:
        raise QueryImageError(f"{depth_name}: depth {depth.shape} does not match the query {query.rgb.shape[:2]}")
    return QueryImage(query.name, query.rgb, depth, (*query.notices, f"depth from {depth_name} (mm)"))


def encode_png(array: np.ndarray) -> bytes:
    """PNG bytes of a uint8 (H, W[, C]) or uint16 (H, W) array (test and export helper)."""
    buf = io.BytesIO()
    Image.fromarray(array).save(buf, format="PNG")
    return buf.getvalue()
