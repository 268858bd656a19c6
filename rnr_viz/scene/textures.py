"""Texture bank for the procedural apartments (the "visually distinct indoor scenes" that stand in for Gibson).

All material textures are synthesised in numpy from a seed (seamlessly tileable, ``S x S`` RGB uint8, with
mid-frequency structure such as planks, tiles, stripes or blotches and no per-texel white noise, so they stay
readable at 128x128 without mip-mapping). Wall pictures are public-domain / CC0 photographs bundled with
scikit-image (see ``PHOTOS`` and ``scenes/CREDITS.md``) or procedural abstract paintings.

A :class:`TextureBank` builds textures lazily and keeps them in the instance (no module-level cache): pass one bank
to many ``generate_apartment`` calls to reuse them.
"""

import zlib
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np
from jaxtyping import Float, UInt8

FloatImg = Float[np.ndarray, "S S 3"]


@dataclass(frozen=True)
class Material:
    """A named surface material."""

    name: str
    """Unique name, ``<family>_<variant>``."""
    family: str
    """Pattern family (planks, tiles, damask...)."""
    kind: str
    """``floor``, ``wall`` or ``furniture``."""
    period_m: float
    """World size of one texture repeat, metres."""
    tint: str
    """Tint style: ``neutral`` (near-grey tints) or ``colour`` (pastel hues)."""


@dataclass(frozen=True)
class Photo:
    """A bundled photograph usable as a wall picture."""

    loader: str
    """Function name in ``skimage.data``."""
    credit: str
    """Author / source."""
    licence: str
    """Licence as stated in scikit-image's documentation."""


PHOTOS: dict[str, Photo] = {
    "astronaut": Photo("astronaut", "NASA (Eileen Collins), via scikit-image", "public domain"),
    "coffee": Photo("coffee", "Rachel Michetti / Pikolo Espresso Bar, via scikit-image", "CC0"),
    "chelsea": Photo("chelsea", "Stefan van der Walt, via scikit-image", "CC0"),
    "rocket": Photo("rocket", "SpaceX (DSCOVR launch), via scikit-image", "public domain"),
    "hubble_deep_field": Photo("hubble_deep_field", "NASA / HubbleSite, via scikit-image", "public domain"),
    "camera": Photo("camera", "Lav Varshney, via scikit-image", "CC0"),
    "clock": Photo("clock", "Stefan van der Walt, via scikit-image", "public domain"),
    "horse": Photo("horse", "Andreas Preuss (openclipart), via scikit-image", "CC0"),
    "retina": Photo("retina", "Mikael Haggstrom (Wikimedia Commons), via scikit-image", "CC0"),
}
"""Photographs shipped inside scikit-image whose documented licence allows redistribution."""

PAINTING_STYLES = ("landscape", "mondrian", "colorfield", "circles", "waves")
"""Procedural abstract painting styles; a painting is named ``paint_<style>_<seed>``."""


def _seed_of(name: str, seed: int) -> int:
    return zlib.crc32(f"{name}:{seed}".encode())


def periodic_noise(rng: np.random.Generator, size: int, sigma_px: float, aspect: float = 1.0) -> Float[np.ndarray, "S S"]:
    """Seamless smooth noise: white noise low-pass filtered in the Fourier domain, zero mean, unit std.

    Args:
        rng: random generator.
        size: side length, pixels.
        sigma_px: spatial smoothing scale along rows (y), pixels; along columns it is ``sigma_px * aspect``.
        aspect: anisotropy (> 1 stretches features along x, e.g. wood grain).
    """
    f = np.fft.fftfreq(size)
    fy, fx = np.meshgrid(f, f, indexing="ij")
    sy, sx = sigma_px, sigma_px * aspect
    filt = np.exp(-2.0 * np.pi**2 * ((fy * sy) ** 2 + (fx * sx) ** 2))
    spec = np.fft.fft2(rng.standard_normal((size, size))) * filt
    out = np.real(np.fft.ifft2(spec))
    return (out - out.mean()) / (out.std() + 1e-9)


def _wrap_blur(img: Float[np.ndarray, "S S"], sigma: float) -> Float[np.ndarray, "S S"]:
    """Gaussian blur with periodic borders (keeps the texture seamless)."""
    f = np.fft.fftfreq(img.shape[0])
    fy, fx = np.meshgrid(f, f, indexing="ij")
    return np.real(np.fft.ifft2(np.fft.fft2(img) * np.exp(-2.0 * np.pi**2 * sigma**2 * (fy**2 + fx**2))))


def _rgb(c: tuple[float, float, float] | np.ndarray) -> np.ndarray:
    return np.asarray(c, np.float64).reshape(1, 1, 3)


def _mix(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> FloatImg:
    return a * (1.0 - t[..., None]) + b * t[..., None]


def _grid(size: int) -> tuple[np.ndarray, np.ndarray]:
    return np.mgrid[:size, :size].astype(np.float64)


def _soft_line(d: np.ndarray, width: float) -> np.ndarray:
    """1 on a line of ``width`` pixels (d = distance to the line), smooth 1-pixel edge."""
    return np.clip(width / 2.0 + 0.5 - np.abs(d), 0.0, 1.0)


# ---- floor families -------------------------------------------------------------------------------------------


def _planks(rng: np.random.Generator, s: int, board: int, length: int, base: tuple) -> FloatImg:
    y, x = _grid(s)
    row = (y // board).astype(int)
    offsets = rng.integers(0, length, size=row.max() + 1)
    xs = (x + offsets[row]) % s
    idx = row * 64 + (xs // length).astype(int)
    tone = rng.uniform(0.82, 1.12, size=idx.max() + 1)[idx]
    grain = periodic_noise(rng, s, 1.2, aspect=14.0)
    img = _rgb(base) * (tone + 0.07 * grain)[..., None]
    seam = np.maximum(_soft_line((y % board) - 0.5, 1.5), _soft_line((xs % length) - 0.5, 1.5))
    return img * (1.0 - 0.45 * seam[..., None])


def _chevron(rng: np.random.Generator, s: int, band: int, board: int, base: tuple) -> FloatImg:
    y, x = _grid(s)
    b = (x // band).astype(int)
    coord = np.where(b % 2 == 0, x + y, y - x + s)
    idx = b * 1000 + (coord // board).astype(int)
    tone = rng.uniform(0.8, 1.15, size=idx.max() + 1)[idx]
    grain = periodic_noise(rng, s, 1.5, aspect=6.0)
    img = _rgb(base) * (tone + 0.06 * grain)[..., None]
    seam = np.maximum(_soft_line(((coord % board) - 0.5) / 1.414, 1.2), _soft_line((x % band) - 0.5, 1.5))
    return img * (1.0 - 0.4 * seam[..., None])


def _basket(rng: np.random.Generator, s: int, block: int, n: int, base: tuple) -> FloatImg:
    y, x = _grid(s)
    by, bx = (y // block).astype(int), (x // block).astype(int)
    horiz = (by + bx) % 2 == 0
    local = np.where(horiz, y % block, x % block)
    strip = block / n
    idx = (by * 64 + bx) * n + (local // strip).astype(int)
    tone = rng.uniform(0.8, 1.15, size=idx.max() + 1)[idx]
    img = _rgb(base) * (tone + 0.05 * periodic_noise(rng, s, 2.0))[..., None]
    seam = np.maximum(_soft_line(((local + 0.5) % strip) - 0.5, 1.2),
                      np.maximum(_soft_line((x % block) - 0.5, 1.5), _soft_line((y % block) - 0.5, 1.5)))
    return img * (1.0 - 0.4 * seam[..., None])


def _tiles(rng: np.random.Generator, s: int, tile: int, c1: tuple, c2: tuple | None, grout: tuple) -> FloatImg:
    y, x = _grid(s)
    ty, tx = (y // tile).astype(int), (x // tile).astype(int)
    idx = ty * 64 + tx
    tone = rng.uniform(0.9, 1.06, size=idx.max() + 1)[idx]
    col = _rgb(c1) if c2 is None else _mix(_rgb(c1), _rgb(c2), ((tx + ty) % 2).astype(float))
    img = col * (tone + 0.04 * periodic_noise(rng, s, 6.0))[..., None]
    g = np.maximum(_soft_line((y % tile) - 0.5, 2.5), _soft_line((x % tile) - 0.5, 2.5))
    return _mix(img, _rgb(grout) * np.ones_like(img), g)


def _carpet(rng: np.random.Generator, s: int, base: tuple, scale: float) -> FloatImg:
    n = 0.6 * periodic_noise(rng, s, scale) + 0.4 * periodic_noise(rng, s, scale / 4.0)
    blot = np.tanh(1.6 * n)
    return _rgb(base) * (1.0 + 0.16 * blot)[..., None]


def _stone(rng: np.random.Generator, s: int, tile: int, base: tuple) -> FloatImg:
    y, x = _grid(s)
    warp = 18.0 * periodic_noise(rng, s, 14.0)
    veins = np.abs(np.sin((x + 0.6 * y + warp) * 2 * np.pi * 3 / s))
    v = np.clip(1.0 - veins * 3.0, 0, 1) ** 2
    img = _rgb(base) * (1.0 - 0.25 * v + 0.05 * periodic_noise(rng, s, 8.0))[..., None]
    g = np.maximum(_soft_line((y % tile) - 0.5, 2.0), _soft_line((x % tile) - 0.5, 2.0))
    return img * (1.0 - 0.35 * g[..., None])


# ---- wall families --------------------------------------------------------------------------------------------


def _plaster(rng: np.random.Generator, s: int, base: tuple) -> FloatImg:
    n = 0.7 * periodic_noise(rng, s, 28.0) + 0.3 * periodic_noise(rng, s, 5.0)
    return _rgb(base) * (1.0 + 0.09 * n)[..., None]


def _stripes(rng: np.random.Generator, s: int, n: int, c1: tuple, c2: tuple) -> FloatImg:
    _, x = _grid(s)
    period = s / n
    widths = rng.uniform(0.2, 0.5)
    t = ((x % period) / period < widths).astype(float)
    t = _wrap_blur(t, 0.8)
    thin = _soft_line(((x + period * 0.75) % period) - 0.5, 1.5)
    img = _mix(_rgb(c1) * np.ones((s, s, 3)), _rgb(c2) * np.ones((s, s, 3)), t)
    return img * (1.0 - 0.15 * thin[..., None]) * (1.0 + 0.03 * periodic_noise(rng, s, 20.0))[..., None]


def _damask(rng: np.random.Generator, s: int, cell: int, petals: int, c1: tuple, c2: tuple) -> FloatImg:
    y, x = _grid(s)
    masks = []
    for oy, ox in ((0.5, 0.5), (0.0, 0.0)):
        dy = (y / cell - oy) % 1.0 - 0.5
        dx = (x / cell - ox) % 1.0 - 0.5
        r = np.hypot(dx, dy)
        th = np.arctan2(dy, dx)
        big = 0.30 * (0.65 + 0.35 * np.cos(petals * th)) if oy > 0 else 0.10 + 0.0 * th
        masks.append(np.clip((big - r) * cell * 0.9, 0, 1))
    ring = _soft_line((np.hypot((x / cell) % 1 - 0.5, (y / cell) % 1 - 0.5) - 0.38) * cell, 1.6)
    t = np.clip(masks[0] + masks[1] + 0.7 * ring, 0, 1)
    return _mix(_rgb(c1) * np.ones((s, s, 3)), _rgb(c2) * np.ones((s, s, 3)), t)


def _dots(rng: np.random.Generator, s: int, cell: int, radius: float, c1: tuple, c2: tuple) -> FloatImg:
    y, x = _grid(s)
    row = (y // cell).astype(int)
    dx = ((x + (row % 2) * cell / 2) % cell) - cell / 2
    dy = (y % cell) - cell / 2
    t = np.clip(radius - np.hypot(dx, dy) + 0.5, 0, 1)
    return _mix(_rgb(c1) * np.ones((s, s, 3)), _rgb(c2) * np.ones((s, s, 3)), t)


def _brick(rng: np.random.Generator, s: int, rows: int, per_row: int, base: tuple) -> FloatImg:
    y, x = _grid(s)
    h, w = s / rows, s / per_row
    row = (y // h).astype(int)
    xs = (x + (row % 2) * w / 2) % s
    idx = row * 64 + (xs // w).astype(int)
    tone = rng.uniform(0.75, 1.15, size=idx.max() + 1)[idx]
    img = _rgb(base) * (tone + 0.06 * periodic_noise(rng, s, 3.0))[..., None]
    m = np.maximum(_soft_line((y % h) - 0.5, 3.0), _soft_line((xs % w) - 0.5, 3.0))
    return _mix(img, _rgb((0.78, 0.76, 0.72)) * np.ones_like(img), m)


def _zigzag(rng: np.random.Generator, s: int, n: int, c1: tuple, c2: tuple) -> FloatImg:
    y, x = _grid(s)
    p = s / n
    tri = np.abs(((x / p) % 1.0) - 0.5) * p
    t = (((y + tri) % p) / p < 0.35).astype(float)
    t = _wrap_blur(t, 0.8)
    return _mix(_rgb(c1) * np.ones((s, s, 3)), _rgb(c2) * np.ones((s, s, 3)), t)


def _plaid(rng: np.random.Generator, s: int, n: int, c1: tuple, c2: tuple) -> FloatImg:
    y, x = _grid(s)
    p = s / n
    t = 0.5 * _soft_line((x % p) - p / 2, p / 6) + 0.5 * _soft_line((y % p) - p / 2, p / 6)
    t = t + 0.4 * _soft_line((x % p) - 2, 1.5) + 0.4 * _soft_line((y % p) - 2, 1.5)
    return _mix(_rgb(c1) * np.ones((s, s, 3)), _rgb(c2) * np.ones((s, s, 3)), np.clip(t, 0, 1))


def _fabric(rng: np.random.Generator, s: int, base: tuple) -> FloatImg:
    y, x = _grid(s)
    weave = 0.5 + 0.5 * np.sin(2 * np.pi * x / 8.0) * np.sin(2 * np.pi * y / 8.0)
    return _rgb(base) * (0.92 + 0.08 * weave + 0.08 * periodic_noise(rng, s, 10.0))[..., None]


WOOD = [(0.62, 0.44, 0.28), (0.74, 0.58, 0.40), (0.48, 0.32, 0.20), (0.82, 0.70, 0.52)]
LIGHT = [(0.93, 0.91, 0.86), (0.88, 0.88, 0.90), (0.95, 0.92, 0.84)]
MID = [(0.70, 0.66, 0.60), (0.62, 0.66, 0.72), (0.74, 0.64, 0.58)]


def _families() -> dict[str, tuple[str, float, str, int, Callable[[np.random.Generator, int, int], FloatImg]]]:
    """family -> (kind, period_m, tint style, variants, builder(rng, size, variant))."""
    return {
        "planks": ("floor", 2.0, "neutral", 4, lambda r, s, v: _planks(r, s, (24, 32, 40, 20)[v], (128, 256, 128, 64)[v], WOOD[v])),
        "chevron": ("floor", 1.5, "neutral", 2, lambda r, s, v: _chevron(r, s, 64, (32, 16)[v], WOOD[v + 1])),
        "basket": ("floor", 1.2, "neutral", 2, lambda r, s, v: _basket(r, s, 64, (4, 3)[v], WOOD[3 - v])),
        "tiles": ("floor", 1.2, "colour", 3, lambda r, s, v: _tiles(r, s, (64, 32, 128)[v], LIGHT[v], None, MID[v])),
        "checker": ("floor", 1.0, "neutral", 2, lambda r, s, v: _tiles(r, s, (64, 32)[v], LIGHT[v], (0.25, 0.25, 0.28), (0.6, 0.6, 0.6))),
        "carpet": ("floor", 1.5, "colour", 3, lambda r, s, v: _carpet(r, s, MID[v], (14.0, 24.0, 9.0)[v])),
        "stone": ("floor", 2.0, "neutral", 2, lambda r, s, v: _stone(r, s, (128, 256)[v], LIGHT[v])),
        "plaster": ("wall", 3.0, "colour", 3, lambda r, s, v: _plaster(r, s, LIGHT[v])),
        "stripes": ("wall", 1.2, "colour", 3, lambda r, s, v: _stripes(r, s, (8, 4, 16)[v], LIGHT[v], MID[v])),
        "damask": ("wall", 1.0, "colour", 3, lambda r, s, v: _damask(r, s, (64, 128, 64)[v], (4, 6, 5)[v], LIGHT[v], MID[v])),
        "dots": ("wall", 1.0, "colour", 2, lambda r, s, v: _dots(r, s, (32, 64)[v], (5.0, 12.0)[v], LIGHT[v], MID[v])),
        "brick": ("wall", 1.0, "neutral", 2, lambda r, s, v: _brick(r, s, (8, 16)[v], (4, 4)[v], ((0.62, 0.34, 0.26), (0.80, 0.74, 0.66))[v])),
        "panel": ("wall", 2.0, "neutral", 2, lambda r, s, v: np.transpose(_planks(r, s, (32, 64)[v], 256, WOOD[v + 1]), (1, 0, 2))),
        "subway": ("wall", 0.8, "colour", 2, lambda r, s, v: _brick(r, s, 8, (4, 2)[v], (0.95, 0.95, 0.94))),
        "zigzag": ("wall", 1.2, "colour", 2, lambda r, s, v: _zigzag(r, s, (8, 4)[v], LIGHT[v], MID[v])),
        "plaid": ("wall", 1.0, "colour", 2, lambda r, s, v: _plaid(r, s, (4, 8)[v], LIGHT[v], MID[v])),
        "wood": ("furniture", 1.0, "neutral", 3, lambda r, s, v: _planks(r, s, (64, 128, 256)[v], 256, WOOD[v])),
        "fabric": ("furniture", 0.5, "colour", 3, lambda r, s, v: _fabric(r, s, (LIGHT + MID)[v + 2])),
        "marble": ("furniture", 1.5, "neutral", 2, lambda r, s, v: _stone(r, s, 256, LIGHT[v])),
    }


def _photo_rgb(photo: Photo) -> UInt8[np.ndarray, "H W 3"]:
    import skimage.data

    img = np.asarray(getattr(skimage.data, photo.loader)())
    if img.dtype == bool:
        img = np.where(img, 40, 235).astype(np.uint8)
    if img.ndim == 2:
        sepia = np.array([1.0, 0.92, 0.78])
        img = np.clip(img[..., None] * sepia, 0, 255).astype(np.uint8)
    return img[..., :3]


def _painting(style: str, rng: np.random.Generator, s: int) -> FloatImg:
    y, x = _grid(s)
    hues = rng.uniform(0.1, 0.95, size=(6, 3))
    img = np.ones((s, s, 3)) * hues[0]
    if style == "landscape":
        sky = _mix(_rgb(hues[1]), _rgb((0.95, 0.9, 0.8)), y / s)
        img = sky
        for k, lvl in enumerate(sorted(rng.uniform(0.45, 0.85, size=3))):
            ridge = lvl * s + 0.08 * s * np.sin(x / s * 2 * np.pi * rng.uniform(1, 3) + rng.uniform(0, 6))
            img = np.where((y > ridge)[..., None], _rgb(hues[2 + k] * (0.5 + 0.15 * k)), img)
        cx, cy = rng.uniform(0.2, 0.8) * s, rng.uniform(0.1, 0.3) * s
        img = np.where((np.hypot(x - cx, y - cy) < s * 0.07)[..., None], _rgb((1.0, 0.9, 0.5)), img)
    elif style == "mondrian":
        img = np.ones((s, s, 3)) * 0.95
        xs = np.sort(rng.uniform(0, s, 3)); ys = np.sort(rng.uniform(0, s, 3))
        cols = [(0.85, 0.1, 0.1), (0.1, 0.2, 0.7), (0.95, 0.8, 0.1)]
        for k in range(3):
            i, j = rng.integers(0, 4, 2)
            x0, x1 = ([0, *xs, s])[i], ([0, *xs, s])[i + 1]; y0, y1 = ([0, *ys, s])[j], ([0, *ys, s])[j + 1]
            img[int(y0):int(y1), int(x0):int(x1)] = cols[k]
        for v in xs: img[:, max(int(v) - 3, 0):int(v) + 3] = 0.05
        for v in ys: img[max(int(v) - 3, 0):int(v) + 3, :] = 0.05
    elif style == "colorfield":
        cut = rng.uniform(0.3, 0.7) * s
        img = _mix(_rgb(hues[1]), _rgb(hues[2]), np.clip((y - cut) / 6.0 + 0.5, 0, 1))
        img = img * (1 + 0.06 * periodic_noise(rng, s, 10.0))[..., None]
    elif style == "circles":
        for k in range(6):
            cx, cy, r = rng.uniform(0, s), rng.uniform(0, s), rng.uniform(0.05, 0.25) * s
            img = np.where((np.hypot(x - cx, y - cy) < r)[..., None], _rgb(hues[k]), img)
    else:  # waves
        t = 0.5 + 0.5 * np.sin((y + 12 * np.sin(x / s * 2 * np.pi * rng.uniform(1, 4))) / s * 2 * np.pi * rng.integers(3, 8))
        img = _mix(_rgb(hues[1]), _rgb(hues[2]), t)
    return img


def _to_u8(img: np.ndarray) -> UInt8[np.ndarray, "S S 3"]:
    return np.clip(img * 255.0 + 0.5, 0, 255).astype(np.uint8)


class TextureBank:
    """Lazily built, per-instance cached material textures and wall pictures."""

    def __init__(self, size: int = 256, seed: int = 0) -> None:
        """Args:
        size: texture side length S, pixels (a power of two >= 32).
        seed: seed of the texture synthesis (the same seed always gives the same pixels).
        """
        if size < 32 or size & (size - 1):
            raise ValueError(f"texture size must be a power of two >= 32, got {size}")
        self.size = size
        self.seed = seed
        self._families = _families()
        self.materials: dict[str, Material] = {}
        for fam, (kind, period, tint, n, _) in self._families.items():
            for v in range(n):
                self.materials[f"{fam}_{v}"] = Material(f"{fam}_{v}", fam, kind, period, tint)
        self._cache: dict[str, np.ndarray] = {}

    def names(self, kind: str, families: tuple[str, ...] | None = None) -> list[str]:
        """Material names of one kind (optionally restricted to some families), in a fixed order."""
        return [m.name for m in self.materials.values() if m.kind == kind and (families is None or m.family in families)]

    def texture(self, name: str) -> UInt8[np.ndarray, "S S 3"]:
        """The (S, S, 3) uint8 texture of material ``name``."""
        if name not in self.materials:
            raise KeyError(f"unknown material {name!r}; known: {sorted(self.materials)}")
        if name not in self._cache:
            fam, variant = name.rsplit("_", 1)
            builder = self._families[fam][4]
            rng = np.random.default_rng(_seed_of(name, self.seed))
            self._cache[name] = _to_u8(builder(rng, self.size, int(variant)))
        return self._cache[name]

    def picture(self, name: str, size: int, aspect: float = 1.0) -> UInt8[np.ndarray, "P P 3"]:
        """A wall picture squeezed into a (size, size) cell; shown on a quad of width/height ``aspect`` it is undistorted.

        Args:
            name: a key of :data:`PHOTOS` or ``paint_<style>_<seed>``.
            size: cell side, pixels.
            aspect: width / height of the quad it will be shown on (the photo is centre-cropped to it).
        """
        key = f"pic:{name}:{size}:{aspect:.3f}"
        if key in self._cache:
            return self._cache[key]
        if name in PHOTOS:
            src = _photo_rgb(PHOTOS[name])
        elif name.startswith("paint_"):
            _, style, seed = name.split("_")
            if style not in PAINTING_STYLES:
                raise KeyError(f"unknown painting style {style!r}")
            src = _to_u8(_painting(style, np.random.default_rng(int(seed)), 256))
        else:
            raise KeyError(f"unknown picture {name!r}")
        h, w = src.shape[:2]
        if w / h > aspect:
            cw = int(h * aspect); src = src[:, (w - cw) // 2:(w - cw) // 2 + cw]
        else:
            ch = int(w / aspect); src = src[(h - ch) // 2:(h - ch) // 2 + ch]
        out = cv2.resize(np.ascontiguousarray(src), (size, size), interpolation=cv2.INTER_AREA)
        self._cache[key] = out
        return out
