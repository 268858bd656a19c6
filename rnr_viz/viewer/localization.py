"""Query localization in the viewer (paper Sec. 4.1, F_loc): heatmap over the current map and the predicted pose.

:class:`QueryLocalizer` composes the encoder (theta_enc), the query embedding m_trg (``rnr_viz.model.query``) and
F_loc (``rnr_viz.model.localizer.Localizer``). :func:`load_query_localizer` finds the trained F_loc weights; when
the module or its weights are missing it returns None and a message the app shows as a notification, and the app
keeps working without localization.
"""

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from jaxtyping import Float

from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.geometry.grid import cell_to_map_xz
from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.model.rnr_map import MapState, RNRMap


def default_localizer_path() -> Path:
    """Where trained F_loc weights are expected (``rnr_viz/weights/localizer.pt``)."""
    return Path(__file__).resolve().parents[1] / "weights" / "localizer.pt"


@dataclass(frozen=True)
class LocalizationResult:
    """Where the query was seen from, on the map it was localized in."""

    heatmap: Float[np.ndarray, "Hm Wm"]
    """Probability per map cell (sums to 1 over observed cells; 0 elsewhere)."""
    cell: tuple[int, int]
    """(row, col) of the heatmap's argmax."""
    pose_map: Pose2D
    """Predicted camera pose in the map frame (argmax cell centre, heading bin centre)."""
    seconds: float


class QueryLocalizer:
    """F_loc on the viewer's map for one RGB-D query (see module docstring)."""

    def __init__(self, model: RNRMap, localizer: torch.nn.Module) -> None:
        self.model = model.eval()
        self.localizer = localizer.eval()

    def localize(self, state: MapState, rgb: np.ndarray, depth: np.ndarray, K: Intrinsics) -> LocalizationResult:
        """Localize an RGB (uint8 H W 3) + z-depth (metres) query on ``state``.

        Raises:
            ValueError: when the map has no observed cell.
        """
        from rnr_viz.model.query import embed_query

        if not bool((state.counts > 0).any()):
            raise ValueError("the map is empty: take a few steps before localizing")
        t0 = time.perf_counter()
        m = self.model.cfg.map
        rgb_t = torch.from_numpy(np.array(rgb, dtype=np.uint8)).permute(2, 0, 1).float().div(255.0)[None]
        depth_t = torch.from_numpy(np.array(depth, dtype=np.float32))[None]
        with torch.no_grad():
            feat = self.model.encode(rgb_t, depth_t)
            q_lat, q_cnt = embed_query(feat, depth_t, K, self.localizer.cfg.query_cells, m.cell_size, m.max_depth)
            out = self.localizer(state.latents[None], state.counts[None], q_lat, q_cnt)
        heat = out.log_heatmap[0].exp().nan_to_num(0.0).numpy()
        r, c = np.unravel_index(int(np.argmax(heat)), heat.shape)
        bins = out.heading_logits.shape[1]
        yaw = 2.0 * math.pi * int(out.heading_logits[0].argmax()) / bins
        x, z = cell_to_map_xz(np.array([r, c]), cells=m.cells, cell_size=m.cell_size)
        return LocalizationResult(heat.astype(np.float32), (int(r), int(c)), Pose2D(float(x), float(z), yaw),
                                  time.perf_counter() - t0)


def load_query_localizer(model: RNRMap, path: Path | None = None) -> tuple[QueryLocalizer | None, str]:
    """The localizer with trained weights, or (None, why not).

    The weights are read with ``rnr_viz.model.localizer.load_checkpoint(path)`` (returning a ``Localizer``).
    """
    path = Path(path) if path is not None else default_localizer_path()
    try:
        from rnr_viz.model import localizer as loc_mod
    except ImportError as e:
        return None, f"localizer not available (rnr_viz.model.localizer: {e})"
    if not path.is_file():
        return None, f"localizer weights not found at {path}"
    load = getattr(loc_mod, "load_checkpoint", None)
    if load is None:
        return None, "rnr_viz.model.localizer has no load_checkpoint(path) yet"
    try:
        return QueryLocalizer(model, load(path)), f"localizer loaded from {path}"
    except (OSError, ValueError, RuntimeError, KeyError) as e:
        return None, f"localizer weights at {path} could not be loaded: {e}"


def random_query_localizer(model: RNRMap, seed: int = 0) -> QueryLocalizer | None:
    """An untrained F_loc (raw latent correlation), for tests and demos without weights; None without the module."""
    try:
        from rnr_viz.model.localizer import Localizer, LocalizerConfig
    except ImportError:
        return None
    with torch.random.fork_rng():  # seeded init without touching the caller's global generator
        torch.manual_seed(seed)
        loc = Localizer(LocalizerConfig(latent_dim=model.cfg.encoder.out_channels))
    return QueryLocalizer(model, loc)
