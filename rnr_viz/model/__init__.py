"""RNR-Map model core: encoder theta_enc, registration F_reg / F_map, decoder F_dec, saved maps, checkpoints."""

from rnr_viz.model.configs import DecoderConfig, EncoderConfig, MapConfig, RNRMapConfig
from rnr_viz.model.decoder import LatentRenderer, RenderOutput, camera_rays_map
from rnr_viz.model.latent_map import LatentMap
from rnr_viz.model.registration import fuse, register_frame
from rnr_viz.model.rnr_map import MapState, RNRMap, default_weights_path, load_checkpoint, save_checkpoint

__all__ = ["DecoderConfig", "EncoderConfig", "LatentMap", "LatentRenderer", "MapConfig", "MapState", "RNRMap",
           "RNRMapConfig", "RenderOutput", "camera_rays_map", "default_weights_path", "fuse", "load_checkpoint",
           "register_frame", "save_checkpoint"]
