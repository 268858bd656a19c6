"""Builds the evaluation's navigation agents by name (the RNR-Map agent, its ablations and the frontier baseline)
from weight paths; each worker process loads the networks once (memoised per path)."""

import functools
import logging
from dataclasses import replace
from pathlib import Path

from rnr_viz.model.rnr_map import RNRMap, default_weights_path, load_checkpoint
from rnr_viz.navigation.agent import NavAgentConfig, RNRNavAgent
from rnr_viz.navigation.frontier import frontier_agent
from rnr_viz.navigation.parts import TrackerAdapter, load_localizer_or_none, load_stopper_or_none

log = logging.getLogger("rnr_viz.navigation")
WEIGHTS_DIR = Path(__file__).resolve().parents[1] / "weights"
VARIANTS = ("rnr", "rnr_no_latent", "rnr_latent_only", "rnr_no_track", "frontier")
"""rnr: full model (F_track under noise); rnr_no_latent: exploration score only; rnr_latent_only: latent score only;
rnr_no_track: full model with odometry only; frontier: Yamauchi frontiers + the same F_stop / last mile."""


@functools.lru_cache(maxsize=4)
def _autoencoder(path: str) -> RNRMap:
    return load_checkpoint(path)


@functools.lru_cache(maxsize=4)
def _localizer(path: str, encoder_fingerprint: str):
    return load_localizer_or_none(Path(path), encoder_fingerprint)


@functools.lru_cache(maxsize=4)
def _stopper(path: str, encoder_fingerprint: str):
    return load_stopper_or_none(Path(path), encoder_fingerprint)


@functools.lru_cache(maxsize=4)
def _fingerprint(ae_path: str) -> str:
    return _autoencoder(ae_path).encoder_fingerprint()


@functools.lru_cache(maxsize=2)
def _tracker(ae_path: str):
    from rnr_viz.model.tracker import Tracker

    return TrackerAdapter(Tracker(_autoencoder(ae_path)))


def make_nav_agent(variant: str, weights: Path | None = None, localizer_weights: Path | None = None,
                   stopper_weights: Path | None = None, noise: bool = False, seed: int = 0,
                   cfg: NavAgentConfig | None = None, look_weights: Path | None = None) -> RNRNavAgent:
    """One of :data:`VARIANTS`; ``look_weights``: an F_loc checkpoint for the latent look's peak and heading
    (``NavAgentConfig.latent_look``; default: the latent score's F_loc).

    Raises:
        ValueError: unknown variant.
        FileNotFoundError: the autoencoder checkpoint is missing (the agent cannot map without it).
        ValueError: F_loc or F_stop weights trained on another encoder than the autoencoder's.
    """
    if variant not in VARIANTS:
        raise ValueError(f"unknown navigation agent {variant!r}; choose from {VARIANTS}")
    ae_path = str(weights or default_weights_path())
    model = _autoencoder(ae_path)
    fp = _fingerprint(ae_path)
    stop = _stopper(str(stopper_weights or WEIGHTS_DIR / "stopper.pt"), fp)
    cfg = replace(cfg or NavAgentConfig(), seed=seed)
    tracker = _tracker(ae_path) if noise and variant != "rnr_no_track" else None  # frontier: same localization
    if variant == "frontier":
        return frontier_agent(model, cfg, tracker=tracker, stop_prob_fn=stop)
    latent = _localizer(str(localizer_weights or WEIGHTS_DIR / "localizer_nav.pt"), fp)
    mode = {"rnr_no_latent": "exploration", "rnr_latent_only": "latent"}.get(variant, "both")
    if mode == "latent" and latent is None:
        raise FileNotFoundError("rnr_latent_only needs the nav F_loc weights (--localizer-weights)")
    cfg = replace(cfg, exploration=replace(cfg.exploration, mode=mode))
    look = None
    if look_weights is not None:
        if not Path(look_weights).is_file():
            raise FileNotFoundError(f"look F_loc weights not found: {look_weights}")
        look = _localizer(str(look_weights), fp)
    return RNRNavAgent(model, cfg, latent_score_fn=latent, tracker=tracker, stop_prob_fn=stop, look_score_fn=look)
