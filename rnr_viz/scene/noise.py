"""Active Neural SLAM actuation and odometry noise (Chaplot et al., ICLR 2020), as used by NRNS and RNR-Map.

The paper's noisy setting (RNR-Map Sec. 4, "with noise") perturbs both what the body does (actuation) and what the
odometry reports, with Gaussian mixtures fitted by Active Neural SLAM on a LoCoBot. The parameters ship in
``rnr_viz/assets/ans_noise_gmm.json``: per action a mixture with full covariances over ``[dx m, dy m, dtheta deg]``.

Frames. In the ANS data ``dx`` is forward, ``dy`` is to the **right** and ``dtheta`` is **clockwise** (degrees, wrapping
at 360): their Habitat code moves the body ``hypot(dx, dy)`` along the heading rotated by ``atan2(-dy, dx)`` (positive
= counter-clockwise = left) and then turns by ``-dtheta``. In our agent frame (forward, left, dyaw with positive yaw =
left) an actuation sample is therefore ``(dx, -dy, -radians(dtheta))``. Mixture means in our frame: forward
0.2456 m; left turn +11.26 deg (its heavier component +11.52 deg) with 1.96 cm of slip to the left; right turn
-11.09 deg with 1.95 cm of slip to the right. The odometry (``sensor_noise_*``) samples are in ANS's relative-pose
frame, which already is (forward, left, dtheta left-positive), and are *added* to the true step, times a noise level.
"""

import json
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from jaxtyping import Float

from rnr_viz.geometry.transforms import Pose2D, wrap_angle
from rnr_viz.scene.types import Action

_ACTION_KEY = {Action.MOVE_FORWARD: "fwd", Action.TURN_LEFT: "left", Action.TURN_RIGHT: "right"}


@dataclass(frozen=True, eq=False)
class GaussianMixture3:
    """A Gaussian mixture over 3-vectors ``[dx m, dy m, dtheta deg]`` with full covariances."""

    weights: Float[np.ndarray, "K"]
    """Component weights, summing to 1."""
    means: Float[np.ndarray, "K 3"]
    """Component means."""
    covariances: Float[np.ndarray, "K 3 3"]
    """Component covariances (symmetric positive definite)."""

    def __post_init__(self) -> None:
        w, mu, cov = (np.asarray(a, dtype=np.float64) for a in (self.weights, self.means, self.covariances))
        k = len(w)
        if k == 0 or mu.shape != (k, 3) or cov.shape != (k, 3, 3):
            raise ValueError(f"bad mixture shapes: weights {w.shape}, means {mu.shape}, covariances {cov.shape}")
        if np.any(w < 0) or abs(w.sum() - 1.0) > 1e-6:
            raise ValueError(f"mixture weights must be >= 0 and sum to 1, got {w}")
        if not np.allclose(cov, cov.transpose(0, 2, 1), rtol=1e-6, atol=1e-12):
            raise ValueError("mixture covariances must be symmetric")
        object.__setattr__(self, "weights", w)
        object.__setattr__(self, "means", mu)
        object.__setattr__(self, "covariances", cov)
        object.__setattr__(self, "_chol", np.linalg.cholesky(cov))  # raises LinAlgError if not positive definite
        object.__setattr__(self, "_cum", np.cumsum(w))

    @staticmethod
    def from_dict(d: dict) -> "GaussianMixture3":
        return GaussianMixture3(np.array(d["weights"]), np.array(d["means"]), np.array(d["covariances"]))

    @property
    def mean(self) -> Float[np.ndarray, "3"]:
        """Mixture mean, sum_k w_k mu_k."""
        return self.weights @ self.means

    @property
    def cov(self) -> Float[np.ndarray, "3 3"]:
        """Mixture covariance, sum_k w_k (Sigma_k + mu_k mu_k^T) - mu mu^T."""
        m = self.mean
        outer = np.einsum("ki,kj->kij", self.means, self.means)
        second = np.einsum("k,kij->ij", self.weights, self.covariances + outer)
        return second - np.outer(m, m)

    def sample(self, rng: np.random.Generator) -> Float[np.ndarray, "3"]:
        """One draw: pick a component by weight, then ``mean + L z`` with ``z ~ N(0, I)``."""
        k = min(int(np.searchsorted(self._cum, rng.random(), side="right")), len(self.weights) - 1)
        return self.means[k] + self._chol[k] @ rng.standard_normal(3)

    def sample_n(self, rng: np.random.Generator, n: int) -> Float[np.ndarray, "N 3"]:
        """``n`` independent draws at once (a different random stream than ``n`` calls of :meth:`sample`)."""
        k = np.minimum(np.searchsorted(self._cum, rng.random(n), side="right"), len(self.weights) - 1)
        z = rng.standard_normal((n, 3))
        return self.means[k] + np.einsum("nij,nj->ni", self._chol[k], z)


def load_noise_models(path: str | Path | None = None) -> dict[str, GaussianMixture3]:
    """The six mixtures (``actuation_noise_{fwd,left,right}``, ``sensor_noise_{fwd,left,right}``) from the JSON file
    (default: the package asset)."""
    if path is None:
        text = resources.files("rnr_viz").joinpath("assets/ans_noise_gmm.json").read_text()
    else:
        text = Path(path).read_text()
    data = json.loads(text)
    need = [f"{kind}_noise_{a}" for kind in ("actuation", "sensor") for a in ("fwd", "left", "right")]
    missing = [k for k in need if k not in data]
    if missing:
        raise ValueError(f"noise model file lacks {missing}")
    return {k: GaussianMixture3.from_dict(data[k]) for k in need}


def actuation_sample_to_agent(sample: Float[np.ndarray, "3"]) -> tuple[float, float, float]:
    """An ANS actuation sample ``[dx, dy, dtheta deg]`` as (forward m, left m, dyaw rad) in our agent frame.

    Moving ``hypot(dx, dy)`` along the heading rotated by ``atan2(-dy, dx)`` is the vector ``(dx, -dy)`` in
    (forward, left); turning by ``-dtheta`` degrees about up is ``dyaw = -radians(dtheta)``, wrapped to [-pi, pi).
    """
    dx, dy, dtheta = (float(v) for v in sample)
    return dx, -dy, wrap_angle(-math.radians(dtheta))


class ActuationNoise:
    """What the body really does for an action: one mixture sample replaces the nominal motion."""

    def __init__(self, seed: int | np.random.SeedSequence = 0, models: dict[str, GaussianMixture3] | None = None):
        models = models if models is not None else load_noise_models()
        self.models = {a: models[f"actuation_noise_{k}"] for a, k in _ACTION_KEY.items()}
        self.rng = np.random.default_rng(seed)

    def sample_motion(self, action: Action) -> tuple[float, float, float]:
        """The motion of one action in the agent frame before it (forward m, left m, dyaw rad); STOP: zeros.

        The translation happens first along the pre-turn heading, then the rotation.
        """
        action = Action(action)
        if action == Action.STOP:
            return 0.0, 0.0, 0.0
        return actuation_sample_to_agent(self.models[action].sample(self.rng))

    def apply(self, pose: Pose2D, action: Action) -> Pose2D:
        """The pose after a noisy action in free space (no walls): translate, then rotate; STOP: ``pose``."""
        if Action(action) == Action.STOP:
            return pose
        forward, left, dyaw = self.sample_motion(action)
        return pose.compose(Pose2D.from_odometry(forward, left, dyaw))


class OdometryNoise:
    """What the odometry reports: the true step plus a mixture sample times ``level`` (STOP: no error)."""

    def __init__(self, seed: int | np.random.SeedSequence = 0, level: float = 1.0,
                 models: dict[str, GaussianMixture3] | None = None):
        if level < 0:
            raise ValueError(f"noise level must be >= 0, got {level}")
        models = models if models is not None else load_noise_models()
        self.models = {a: models[f"sensor_noise_{k}"] for a, k in _ACTION_KEY.items()}
        self.level = float(level)
        self.rng = np.random.default_rng(seed)

    def report(self, true_delta: tuple[float, float, float], action: Action) -> tuple[float, float, float]:
        """Noisy (forward m, left m, dyaw rad) for a true relative pose change of one step.

        The sample ``[dx m, dy m, dtheta deg]`` is in (forward, left, dtheta) already; dtheta is turned into radians.
        """
        action = Action(action)
        forward, left, dyaw = (float(v) for v in true_delta)
        if action == Action.STOP:
            return forward, left, dyaw
        dx, dy, dtheta = self.models[action].sample(self.rng) * self.level
        return forward + float(dx), left + float(dy), dyaw + math.radians(float(dtheta))


def odometry_bias(models: dict[str, GaussianMixture3] | None = None, level: float = 1.0
                  ) -> dict[str, Float[np.ndarray, "3"]]:
    """The odometry's mean error per motion (``forward``, ``left``, ``right``): the sensor mixtures' means times
    ``level``, as (forward m, left m, dyaw rad) added to the true step. An oracle calibration subtracts it."""
    models = models if models is not None else load_noise_models()
    out = {}
    for motion, key in (("forward", "fwd"), ("left", "left"), ("right", "right")):
        m = models[f"sensor_noise_{key}"].mean * level
        out[motion] = np.array([m[0], m[1], math.radians(m[2])])
    return out
