"""Frozen configurations of the RNR-Map autoencoder (encoder theta_enc, registration F_reg, decoder F_dec).

Defaults are the measured choices documented in ``rnr_viz/model/MODEL_CARD.md``.
"""

from dataclasses import asdict, dataclass, field
from typing import Any

from rnr_viz.conventions import CAMERA_HEIGHT, HFOV_DEG, LATENT_DIM, MAP_CELL_SIZE, MAP_CELLS, MAX_DEPTH


@dataclass(frozen=True)
class EncoderConfig:
    """Encoder theta_enc: RGB-D image -> per-pixel latent features at half resolution."""

    in_channels: int = 4
    """RGB + depth / max_depth."""
    stem_channels: int = 64
    """Channels of the first 3x3 convolution."""
    block_channels: int = 96
    """Channels of the down-sampling residual block (the reference uses 128; 96 measured 2x faster)."""
    out_channels: int = LATENT_DIM
    """Latent dimension D."""
    max_depth: float = MAX_DEPTH
    """Depth normaliser, metres (input channel = depth / max_depth)."""
    height_input: bool = False
    """Add a fifth input channel: each pixel's height above the floor (from its depth, the camera's height and the
    vertical field of view; ``height / height_scale``, 0 on invalid depth). A map cell averages everything seen in its
    0.25 m column (floor and wall); knowing each pixel's height, the encoder can keep them in different channels.
    Off for the shipped weights (trained on RGB-D alone)."""
    hfov_deg: float = HFOV_DEG
    """Horizontal field of view of the input images, degrees (square pixels, principal point at the centre)."""
    camera_height: float = CAMERA_HEIGHT
    """Camera height above the floor, metres (no tilt)."""
    height_scale: float = 3.0
    """Height normaliser of the height channel, metres."""


@dataclass(frozen=True)
class MapConfig:
    """Map geometry shared by F_reg and F_dec."""

    cells: int = MAP_CELLS
    """Map side length Hm = Wm, cells."""
    cell_size: float = MAP_CELL_SIZE
    """Cell side, metres."""
    max_depth: float = MAX_DEPTH
    """Depth at or beyond which a pixel is not registered, metres."""


@dataclass(frozen=True)
class DecoderConfig:
    """Decoder F_dec: GSN-style locally conditioned radiance field with a per-pixel colour head."""

    latent_dim: int = LATENT_DIM
    """Latent dimension D."""
    width: int = 64
    """Width of the modulated MLP."""
    layers: int = 4
    """Number of modulated linear layers."""
    feature_dim: int = 32
    """Accumulated per-ray feature size (input of the colour head)."""
    head_hidden: int = 64
    """Hidden width of the per-pixel colour head."""
    pos_freqs: int = 6
    """Positional-encoding frequencies of the (cell-local x, z, global height) position."""
    dir_freqs: int = 2
    """Positional-encoding frequencies of the view direction."""
    samples: int = 32
    """Samples per ray."""
    near: float = 0.1
    """First sample depth, metres (z-depth for camera-z = 1 directions)."""
    far: float = 8.0
    """Last sample depth, metres."""
    height_scale: float = 3.0
    """Heights in [0, height_scale] m map to [-1, 1] before the positional encoding."""
    density_bias: float = -1.0
    """Initial pre-softplus density offset."""
    background: float = 0.5
    """Grey level composited behind every ray (empty rays render this colour)."""
    group_size: int = 8
    """Samples evaluated per ray-marching group; rays whose transmittance fell below ``stop_transmittance`` are not
    evaluated in later groups."""
    stop_transmittance: float = 1e-3
    """Early ray termination threshold."""
    small_group_size: int = 16
    """Group size for batches of fewer than 1,024 rays (tracking's 200-pixel batches, forward + backward): two
    groups of 16 were 26 % faster than one group of all 32 samples and 5 % faster than groups of 8 (interleaved, 40
    poses, 1 thread); the result differs from one group only by the terminated rays' remaining < 1e-3 weight."""
    context_layers: int = 0
    """3x3 convolutions over the latent map before the lookup (0 = none): ``table = latent + conv(latent, observed)``
    on observed cells, the last layer zero-initialised (starts as the plain lookup). A sample then also sees the
    cells around its own (2 layers: 5 x 5 cells), e.g. the floor colour of the floor-only cells next to a wall's
    column, which the column's own latent averages with the wall's."""
    context_width: int = 64
    """Hidden channels of the context convolutions."""
    context2_layers: int = 0
    """A second context stage after the first (0 = none): the same residual block of ``context2_layers`` 3x3
    convolutions, dilated by ``context2_dilation`` and zero-initialised, so a decoder fine-tuned from one with the
    first stage starts exactly where that one was; 2 layers dilated 2 widen the cells a sample sees from 5 x 5 to
    13 x 13."""
    context2_dilation: int = 2
    """Dilation of the second context stage's convolutions."""
    latent_to_mlp: bool = False
    """Concatenate the interpolated latent to the MLP's input (besides modulating its layers): the first layer then
    reads the latent linearly instead of only through the modulation of the position encoding."""
    latent_to_head: bool = False
    """Composite the interpolated latent along the ray with the rendering weights and feed it to the colour head
    next to the accumulated feature: a direct path from the cell's latent to the pixel colour. (The shipped latents
    hold the cells' colours (an MLP probe reads a cell's mean colour from its latent with R^2 0.94) that the
    modulation-only decoder rendered desaturated.)"""


@dataclass(frozen=True)
class RNRMapConfig:
    """The whole autoencoder."""

    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    decoder: DecoderConfig = field(default_factory=DecoderConfig)
    map: MapConfig = field(default_factory=MapConfig)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @staticmethod
    def from_dict(d: dict[str, Any]) -> "RNRMapConfig":
        """Inverse of :meth:`to_dict`; unknown keys raise ValueError."""
        try:
            return RNRMapConfig(
                encoder=EncoderConfig(**d.get("encoder", {})),
                decoder=DecoderConfig(**d.get("decoder", {})),
                map=MapConfig(**d.get("map", {})),
            )
        except TypeError as e:
            raise ValueError(f"bad RNRMapConfig dict: {e}") from e
