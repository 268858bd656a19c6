"""The scene picker's catalogue: shipped scenes (``scenes/*.glb``), generated test / val apartments and a mesh given
on the command line, each under a short key (``shipped/apartment_a``, ``test/apt_3000``, ``cli/my_mesh``).

Generated split scenes are made on first use (``rnr_viz.scene.splits.scene_path``, a few seconds each).
"""

from dataclasses import dataclass
from pathlib import Path

from rnr_viz.scene.mesh_io import SceneLoadError, load_scene
from rnr_viz.scene.splits import SPLITS
from rnr_viz.scene.types import SceneMesh
from rnr_viz.tasks.episodes import Episode

REPO_ROOT = Path(__file__).resolve().parents[2]
SHIPPED_DIR = REPO_ROOT / "scenes"
CACHE_ROOT = REPO_ROOT / "cache" / "scenes"
PICKER_SPLITS: tuple[str, ...] = ("test", "val")


class SceneFileError(ValueError):
    """A scene cannot be used (missing, unreadable, no floor)."""


@dataclass(frozen=True)
class SceneEntry:
    """One picker entry: its key, the file (None for generated scenes not made yet) and the split seed, if any."""

    key: str
    path: Path | None
    split: str | None = None
    seed: int | None = None

    def resolve(self) -> Path:
        """The scene file, generating a split scene when it is missing."""
        if self.split is not None and self.seed is not None:
            from rnr_viz.scene.splits import scene_path

            return scene_path(self.split, self.seed, CACHE_ROOT)
        assert self.path is not None
        return self.path


def catalogue(cli_scene: Path | None = None) -> dict[str, SceneEntry]:
    """All picker entries by key, the command-line scene (if any, and not a shipped one) first."""
    out: dict[str, SceneEntry] = {}
    shipped = sorted(SHIPPED_DIR.glob("*.glb")) if SHIPPED_DIR.is_dir() else []
    known = [p.resolve() for p in shipped] + [(CACHE_ROOT / s / f"apt_{seed}.glb").resolve()
                                              for s in PICKER_SPLITS for seed in SPLITS[s]]
    if cli_scene is not None and Path(cli_scene).resolve() not in known:
        out[f"cli/{Path(cli_scene).stem}"] = SceneEntry(f"cli/{Path(cli_scene).stem}", Path(cli_scene))
    for p in shipped:
        out[f"shipped/{p.stem}"] = SceneEntry(f"shipped/{p.stem}", p)
    for split in PICKER_SPLITS:
        for seed in SPLITS[split]:
            key = f"{split}/apt_{seed}"
            out[key] = SceneEntry(key, CACHE_ROOT / split / f"apt_{seed}.glb", split, seed)
    return out


def key_for_path(entries: dict[str, SceneEntry], path: Path) -> str | None:
    """The entry whose file is ``path`` (None if none)."""
    rp = Path(path).resolve()
    for key, e in entries.items():
        if e.path is not None and e.path.resolve() == rp:
            return key
    return None


def load_scene_file(path: Path, up_axis: str = "y") -> SceneMesh:
    """Load a scene file.

    Raises:
        SceneFileError: with a message naming the file and the reason (missing, unreadable, no floor).
    """
    path = Path(path)
    if not path.is_file():
        raise SceneFileError(f"scene file not found: {path}")
    try:
        return load_scene(path, up_axis=up_axis)  # type: ignore[arg-type]
    except SceneLoadError as exc:
        raise SceneFileError(str(exc)) from exc


def episodes_for_scene(episodes: list[Episode], path: Path | None) -> list[Episode]:
    """The episodes whose ``scene_id`` names ``path`` (same file name and split folder)."""
    if path is None:
        return []
    p = Path(path)
    return [e for e in episodes if Path(e.scene_id).name == p.name and Path(e.scene_id).parent.name == p.parent.name]
