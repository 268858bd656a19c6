"""One checkpoint layout for every network of rnr-viz: ``{format, config, state_dict, meta}`` written atomically.

Each model module (``rnr_map``, ``localizer``, ``stopper``) keeps its own format number and config class and calls
these helpers, so missing, corrupt, foreign and mismatched files fail the same clear way everywhere.
"""

import hashlib
import json
from pathlib import Path
from typing import Any

import torch
from torch import nn


def save_module(module: nn.Module, config: dict[str, Any], fmt: int, path: str | Path,
                meta: dict[str, Any] | None = None) -> Path:
    """Write ``{format, config, state_dict, meta}`` to ``path`` (parent dirs created, atomic rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {"format": fmt, "config": config, "state_dict": module.state_dict(),
               "meta": json.loads(json.dumps(meta or {}, default=str))}
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)
    return path


def read_payload(path: str | Path, fmt: int, what: str) -> dict[str, Any]:
    """Load and check a checkpoint dict of format ``fmt``; FileNotFoundError / ValueError name ``what`` and the path."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} checkpoint not found: {path}")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - torch raises many types on corrupt files
        raise ValueError(f"corrupt or unreadable {what} checkpoint {path}: {e}") from e
    if not isinstance(payload, dict) or payload.get("format") != fmt or "state_dict" not in payload:
        raise ValueError(f"{path} is not an {what} checkpoint (format {fmt})")
    return payload


def load_weights(module: nn.Module, payload: dict[str, Any], path: str | Path) -> nn.Module:
    """Load ``payload``'s weights into ``module`` (ValueError when they do not fit its config); eval mode."""
    try:
        module.load_state_dict(payload["state_dict"])
    except RuntimeError as e:
        raise ValueError(f"weights in {path} do not match their config: {e}") from e
    return module.eval()


def state_fingerprint(module: nn.Module) -> str:
    """16 hex digits of SHA-256 over a module's state (names, shapes, float32 values): identifies exact weights."""
    h = hashlib.sha256()
    for name, t in sorted(module.state_dict().items()):
        h.update(name.encode())
        h.update(str(tuple(t.shape)).encode())
        h.update(t.detach().to(torch.float32).contiguous().numpy().tobytes())
    return h.hexdigest()[:16]


def check_encoder_fingerprint(meta: dict[str, Any] | None, fingerprint: str | None, what: str, path: str | Path) -> None:
    """ValueError when ``meta`` records the encoder a network was trained on (``encoder_fingerprint``) and the
    encoder it is about to be used with (``fingerprint``) differs: its inputs would be another encoder's latents."""
    trained_on = (meta or {}).get("encoder_fingerprint")
    if fingerprint is None or trained_on is None or trained_on == fingerprint:
        return
    raise ValueError(f"{what} {path} was trained on the latents of encoder {trained_on}, but the autoencoder in use has "
                     f"encoder {fingerprint}: retrain it on this autoencoder (python -m rnr_viz.train ... "
                     f"--autoencoder/--weights PATH) or load the autoencoder it was trained with")
