"""Colour maps for the viewer's image panels (depth now; heatmaps and maps later), all returning uint8 RGB.

Display only: nothing in the RNR-Map pipeline reads these images. The look-up tables come from OpenCV's
``applyColorMap`` (turbo, viridis, inferno, ...), converted once from BGR to RGB.
"""

from functools import lru_cache
from typing import Literal

import cv2
import numpy as np
from jaxtyping import Float, UInt8

from rnr_viz.conventions import MAX_DEPTH

ColormapName = Literal["turbo", "viridis", "inferno", "magma", "plasma", "gray"]
"""Colour maps the viewer offers."""

_CV2_MAPS: dict[str, int] = {
    "turbo": cv2.COLORMAP_TURBO,
    "viridis": cv2.COLORMAP_VIRIDIS,
    "inferno": cv2.COLORMAP_INFERNO,
    "magma": cv2.COLORMAP_MAGMA,
    "plasma": cv2.COLORMAP_PLASMA,
}


@lru_cache(maxsize=None)
def colormap_lut(name: ColormapName) -> UInt8[np.ndarray, "256 3"]:
    """The 256-entry RGB look-up table of a colour map (read-only array).

    Args:
        name: colour map name.

    Raises:
        ValueError: for an unknown name.
    """
    if name == "gray":
        lut = np.repeat(np.arange(256, dtype=np.uint8)[:, None], 3, axis=1)
    elif name in _CV2_MAPS:
        bgr = cv2.applyColorMap(np.arange(256, dtype=np.uint8)[:, None], _CV2_MAPS[name])  # (256, 1, 3)
        lut = np.ascontiguousarray(bgr[:, 0, ::-1])
    else:
        raise ValueError(f"unknown colour map {name!r}; choose one of {sorted([*_CV2_MAPS, 'gray'])}")
    lut.setflags(write=False)
    return lut


def apply_colormap(
    values: Float[np.ndarray, "H W"],
    vmin: float,
    vmax: float,
    name: ColormapName = "turbo",
    invalid: Float[np.ndarray, "H W"] | None = None,
    invalid_rgb: tuple[int, int, int] = (0, 0, 0),
) -> UInt8[np.ndarray, "H W 3"]:
    """Map a scalar image to RGB, linearly between ``vmin`` and ``vmax`` (clipped).

    Args:
        values: scalar image.
        vmin: value shown with the first colour.
        vmax: value shown with the last colour (must exceed ``vmin``).
        name: colour map.
        invalid: optional boolean mask of pixels painted ``invalid_rgb`` (NaNs are always invalid).
        invalid_rgb: colour of invalid pixels.

    Returns:
        RGB image.
    """
    values = np.asarray(values, dtype=np.float32)
    if values.ndim != 2:
        raise ValueError(f"values must be an (H, W) image, got shape {values.shape}")
    if not vmax > vmin:
        raise ValueError(f"vmax ({vmax}) must be greater than vmin ({vmin})")
    bad = ~np.isfinite(values)
    if invalid is not None:
        bad |= np.asarray(invalid, dtype=bool)
    t = np.clip((np.nan_to_num(values) - vmin) / (vmax - vmin), 0.0, 1.0)
    rgb = colormap_lut(name)[np.round(t * 255.0).astype(np.uint8)]
    rgb[bad] = invalid_rgb
    return rgb


def colorize_depth(
    depth: Float[np.ndarray, "H W"], max_depth: float = MAX_DEPTH, name: ColormapName = "turbo"
) -> UInt8[np.ndarray, "H W 3"]:
    """Colour a z-depth image (metres; 0 = no hit, shown black) from 0 m to ``max_depth``.

    >>> colorize_depth(np.array([[0.0, 5.0]], np.float32)).shape
    (1, 2, 3)
    """
    depth = np.asarray(depth, dtype=np.float32)
    return apply_colormap(depth, 0.0, max_depth, name=name, invalid=depth <= 0.0)
