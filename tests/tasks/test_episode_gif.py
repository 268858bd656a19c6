"""The episode GIF: one frame per kept step with the three panels, from the shared loop (oracle on a generated
apartment episode), and the top-down mapping."""

from pathlib import Path

import imageio.v2 as imageio
import numpy as np

from rnr_viz.tasks.episode_gif import TILE, GifConfig, TopDown, film
from rnr_viz.tasks.episodes import load_episodes
from rnr_viz.tasks.make_episodes import MakeEpisodesConfig
from rnr_viz.tasks.make_episodes import main as make_main


def test_topdown_maps_world_to_pixels() -> None:
    nav = np.zeros((100, 100), bool)
    nav[20:80, 30:70] = True
    top = TopDown(nav, np.array([-5.0, -5.0]), 0.1, size=200, focus_xz=np.array([[0.0, 0.0]]), margin=2.0)
    # a 4 m square centred on (0, 0) at 200 px: 50 px per metre, (0, 0) in the middle
    assert np.allclose(top.px(np.array([0.0, 0.0])), [100, 100], atol=3)
    assert np.allclose(top.px(np.array([1.0, -1.0])) - top.px(np.array([0.0, 0.0])), [50, -50], atol=3)
    assert top.background.shape == (200, 200, 3)


def test_film_oracle_episode(tmp_path: Path) -> None:
    eps_path = tmp_path / "eps.json.gz"
    make_main(MakeEpisodesConfig(split="test", per_split=1, max_scenes=1, scene_root=str(tmp_path / "scenes"),
                                 out=eps_path))
    ep = load_episodes(eps_path)[0]
    out, m = film(GifConfig(episode_id=ep.episode_id, agent="oracle", episodes=eps_path, out=tmp_path / "e.gif",
                            every=5, fps=2))
    assert m["success_habitat"] == 1.0
    frames = imageio.mimread(out)
    assert frames[0].shape[:2] == (28 + TILE, 3 * TILE)
    assert len(frames) >= 3
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 1.0  # the view and the map changed
