"""Active Neural SLAM noise mixtures: moments, sampling, and their signs in our agent frame."""

import math

import numpy as np
import pytest

from rnr_viz.geometry.transforms import Pose2D
from rnr_viz.scene.noise import (
    ActuationNoise,
    GaussianMixture3,
    OdometryNoise,
    actuation_sample_to_agent,
    load_noise_models,
)
from rnr_viz.scene.types import Action

N = 20_000
Z = 5.0  # tolerance in standard errors


@pytest.fixture(scope="module")
def models():
    return load_noise_models()


def _check_moments(x: np.ndarray, mean: np.ndarray, cov: np.ndarray) -> None:
    """Sample mean and covariance within Z standard errors (SEs estimated from the sample itself)."""
    n = len(x)
    se_mean = x.std(0, ddof=1) / math.sqrt(n)
    assert np.all(np.abs(x.mean(0) - mean) < Z * se_mean), (x.mean(0), mean, se_mean)
    c = x - mean
    for i in range(3):
        for j in range(i, 3):
            prod = c[:, i] * c[:, j]
            se = prod.std(ddof=1) / math.sqrt(n)
            assert abs(prod.mean() - cov[i, j]) < Z * se, (i, j, prod.mean(), cov[i, j], se)


def test_all_six_models_load(models):
    assert sorted(models) == sorted(
        f"{k}_noise_{a}" for k in ("actuation", "sensor") for a in ("fwd", "left", "right")
    )
    for g in models.values():
        assert abs(g.weights.sum() - 1.0) < 1e-9
        assert np.all(np.linalg.eigvalsh(g.cov) > 0)


@pytest.mark.parametrize("name", ["actuation_noise_fwd", "actuation_noise_left", "actuation_noise_right",
                                  "sensor_noise_fwd", "sensor_noise_left", "sensor_noise_right"])
def test_sampled_moments_match_the_mixture(models, name):
    g = models[name]
    x = g.sample_n(np.random.default_rng(7), N)
    _check_moments(x, g.mean, g.cov)


def test_single_draws_follow_the_same_mixture(models):
    g = models["actuation_noise_fwd"]
    rng = np.random.default_rng(3)
    x = np.array([g.sample(rng) for _ in range(N)])
    _check_moments(x, g.mean, g.cov)


def test_mixture_moments_analytic():
    g = GaussianMixture3(np.array([0.25, 0.75]), np.array([[0.0, 0, 0], [4.0, 0, 0]]),
                         np.stack([np.eye(3), 2 * np.eye(3)]))
    assert np.allclose(g.mean, [3.0, 0, 0])
    # var_x = sum w (s2 + mu^2) - mean^2 = 0.25 * 1 + 0.75 * (2 + 16) - 9 = 4.75
    assert np.allclose(np.diag(g.cov), [4.75, 1.75, 1.75])


def test_bad_mixtures_are_rejected():
    with pytest.raises(ValueError, match="sum to 1"):
        GaussianMixture3(np.array([0.5, 0.6]), np.zeros((2, 3)), np.stack([np.eye(3)] * 2))
    with pytest.raises(ValueError, match="shapes"):
        GaussianMixture3(np.array([1.0]), np.zeros((1, 2)), np.eye(3)[None])
    with pytest.raises(ValueError, match="symmetric"):
        GaussianMixture3(np.array([1.0]), np.zeros((1, 3)), np.triu(np.ones((3, 3)))[None])


def test_actuation_signs_in_our_frame(models):
    # component means mapped to (forward, left, dyaw): left turns turn left (+), right turns right (-)
    left = [actuation_sample_to_agent(m) for m in models["actuation_noise_left"].means]
    right = actuation_sample_to_agent(models["actuation_noise_right"].means[0])
    fwd = actuation_sample_to_agent(models["actuation_noise_fwd"].mean)
    assert math.degrees(left[0][2]) == pytest.approx(11.516, abs=1e-3)  # the README's "about +11.5 deg"
    assert math.degrees(right[2]) == pytest.approx(-11.090, abs=1e-3)
    assert fwd[0] == pytest.approx(0.2456, abs=1e-4) and abs(fwd[1]) < 0.003
    assert left[0][1] == pytest.approx(0.0201, abs=1e-4) and right[1] == pytest.approx(-0.0195, abs=1e-4)


def _apply_many(noise: ActuationNoise, action: Action, n: int) -> np.ndarray:
    """(forward, left, dyaw) of ``n`` noisy actions from the identity pose."""
    out = np.empty((n, 3))
    for i in range(n):
        p = noise.apply(Pose2D.identity(), action)
        out[i] = p.to_odometry()
    return out


def test_actuation_apply_means(models):
    noise = ActuationNoise(seed=11)
    n = 5000
    left = _apply_many(noise, Action.TURN_LEFT, n)
    right = _apply_many(noise, Action.TURN_RIGHT, n)
    fwd = _apply_many(noise, Action.MOVE_FORWARD, n)
    g = models["actuation_noise_left"]
    # analytic mixture mean of the turn in our frame: -(mean dtheta - 360) = +11.26 deg (components 11.52 / 10.93)
    left_mean = -(g.mean[2] - 360.0)
    se = math.degrees(left[:, 2].std()) / math.sqrt(n)
    assert abs(math.degrees(left[:, 2].mean()) - left_mean) < Z * se
    assert 11.0 < math.degrees(left[:, 2].mean()) < 11.6
    assert -11.3 < math.degrees(right[:, 2].mean()) < -10.9
    assert left[:, 1].mean() == pytest.approx(0.0196, abs=3e-4)  # ~2 cm of slip to the left
    assert right[:, 1].mean() == pytest.approx(-0.0195, abs=3e-4)
    assert fwd[:, 0].mean() == pytest.approx(0.2456, abs=3e-4)  # "a forward step moves 0.245 m"
    assert abs(math.degrees(fwd[:, 2].mean())) < 0.05
    # translation happens before the turn: the distance moved equals hypot(dx, dy) of the sample
    assert np.all(np.hypot(fwd[:, 0], fwd[:, 1]) > 0.22)


def test_actuation_stop_and_determinism():
    a, b = ActuationNoise(seed=5), ActuationNoise(seed=5)
    p = Pose2D(1.0, 2.0, 0.3)
    assert a.apply(p, Action.STOP) == p
    for act in (Action.MOVE_FORWARD, Action.TURN_LEFT, Action.TURN_RIGHT):
        assert a.apply(p, act) == b.apply(p, act)
    assert ActuationNoise(seed=6).apply(p, Action.MOVE_FORWARD) != ActuationNoise(seed=5).apply(p, Action.MOVE_FORWARD)


def test_odometry_noise(models):
    true = (0.25, 0.0, 0.0)
    odo = OdometryNoise(seed=2)
    x = np.array([odo.report(true, Action.MOVE_FORWARD) for _ in range(N)]) - np.array(true)
    x[:, 2] = np.degrees(x[:, 2])
    g = models["sensor_noise_fwd"]
    _check_moments(x, g.mean, g.cov)
    assert OdometryNoise(seed=2).report(true, Action.STOP) == true
    assert OdometryNoise(seed=2, level=0.0).report(true, Action.TURN_LEFT) == true
    # level scales the error
    d1 = np.array([OdometryNoise(seed=9, level=1.0).report((0, 0, 0), Action.TURN_LEFT)])
    d2 = np.array([OdometryNoise(seed=9, level=2.0).report((0, 0, 0), Action.TURN_LEFT)])
    assert np.allclose(d2, 2 * d1)
    with pytest.raises(ValueError, match="level"):
        OdometryNoise(level=-1.0)
