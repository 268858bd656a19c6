"""F_stop: egocentric crop, shapes, checkpoint round trip, and a few-step overfit whose loss falls."""

import math

import pytest
import torch

from rnr_viz.model.stopper import (Stopper, StopperConfig, egocentric_crop, load_stopper, pose_correlation,
                                   save_stopper)


def test_crop_identity_and_rotation():
    torch.manual_seed(0)
    lat = torch.randn(1, 4, 64, 64)
    cnt = torch.ones(1, 64, 64)
    c_lat, c_cnt = egocentric_crop(lat, cnt, torch.zeros(1, 3), 9, 0.25)
    assert torch.equal(c_lat[0], lat[0, :, 28:37, 28:37]) and torch.equal(c_cnt[0], cnt[0, 28:37, 28:37])
    # agent at +90 deg (looking along map -X): its "ahead" (crop row 0 side) is the map's low columns
    r_lat, _ = egocentric_crop(lat, cnt, torch.tensor([[0.0, 0.0, math.pi / 2]]), 9, 0.25)
    assert torch.allclose(r_lat[0], torch.rot90(lat[0, :, 28:37, 28:37], -1, dims=(-2, -1)))  # inverse of Rot(+90)
    # outside the map: unobserved
    _, far = egocentric_crop(lat, cnt, torch.tensor([[100.0, 0.0, 0.0]]), 9, 0.25)
    assert float(far.sum()) == 0.0


def test_shapes_and_checkpoint(tmp_path):
    cfg = StopperConfig()
    m = Stopper(cfg)
    B, n = 3, cfg.cells
    out = m(torch.randn(B, 32, n, n), torch.ones(B, n, n), torch.randn(B, 32, n, n), torch.ones(B, n, n))
    assert out.shape == (B,)
    with pytest.raises(ValueError):
        m(torch.randn(B, 32, 32, 32), torch.ones(B, 32, 32), torch.randn(B, 32, n, n), torch.ones(B, n, n))
    p = save_stopper(m, tmp_path / "stopper.pt", {"step": 1})
    m2 = load_stopper(p)
    x = (torch.randn(1, 32, n, n), torch.ones(1, n, n), torch.randn(1, 32, n, n), torch.ones(1, n, n))
    m.eval()
    assert torch.allclose(m(*x), m2(*x))
    prob = m2.probability(torch.randn(32, 128, 128), torch.ones(128, 128), torch.zeros(3), x[2][0], x[3][0])
    assert 0.0 <= prob <= 1.0
    with pytest.raises(FileNotFoundError):
        load_stopper(tmp_path / "missing.pt")


def test_overfit_loss_falls():
    torch.manual_seed(0)
    n = 17
    m = Stopper(StopperConfig(cells=n, embed_dim=32, conv_channels=32))
    q = torch.randn(8, 32, n, n)
    crop = torch.where(torch.arange(8).view(8, 1, 1, 1) % 2 == 0, q, torch.randn(8, 32, n, n))  # positives = same map
    y = (torch.arange(8) % 2 == 0).float()
    ones = torch.ones(8, n, n)
    opt = torch.optim.Adam(m.parameters(), lr=1e-3)
    losses = []
    for _ in range(20):
        loss = torch.nn.functional.binary_cross_entropy_with_logits(m(crop, ones, q, ones), y)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.5 * losses[0]


@pytest.mark.parametrize("k_rot", [0, 1, 2])
def test_pose_correlation_finds_a_rotated_shifted_target(k_rot):
    """The crop holds m_trg turned by k x 90 deg and moved by (dy, dx) = (4, -2) cells: the correlation (pooled 2x,
    so (2, -1) pooled cells) peaks there; the centred copy peaks at the centre."""
    torch.manual_seed(k_rot)
    n, D = 33, 8
    smooth = torch.nn.functional.avg_pool2d(torch.randn(1, D, n, n), 5, 1, 2)  # neighbours alike, as real latents
    q = torch.nn.functional.normalize(smooth, dim=1)
    q_cnt = torch.zeros(1, n, n)
    q_cnt[:, 8:25, 8:25] = 1.0
    q = q * q_cnt[:, None]
    turned, t_cnt = torch.rot90(q, k_rot, dims=(-2, -1)), torch.rot90(q_cnt, k_rot, dims=(-2, -1))
    crop = torch.roll(turned, shifts=(4, -2), dims=(-2, -1))
    crop_cnt = torch.roll(t_cnt, shifts=(4, -2), dims=(-2, -1))
    pc = pose_correlation(crop, crop_cnt, q, q_cnt, rotations=36, pool=2)
    m = pc.shape[-1]
    assert m == 17
    peak = divmod(int(pc[0].argmax()), m)
    assert peak == (8 + 2, 8 - 1)
    top2 = pc[0].flatten().topk(2).values
    assert float(top2[0]) > 0.6 and float(top2[0]) > 1.1 * float(top2[1])  # a clear peak, most of m_trg explained
    centred = pose_correlation(turned, t_cnt, q, q_cnt, rotations=36, pool=2)
    assert divmod(int(centred[0].argmax()), m) == (8, 8)


def test_target_features_computed_once_give_the_same_probabilities():
    """The agent computes F_stop's target part once per episode: bit-identical to computing it every step, and
    recomputed for a new target or one changed in place."""
    from rnr_viz.geometry.transforms import Pose2D
    from rnr_viz.model.rnr_map import MapState
    from rnr_viz.navigation.parts import QueryMap, stop_prob_from_stopper

    torch.manual_seed(0)
    m = Stopper().eval()
    n = m.cfg.cells
    lat, cnt = torch.randn(32, 128, 128), (torch.rand(128, 128) > 0.3).float()
    q_lat, q_cnt = torch.randn(32, n, n), (torch.rand(n, n) > 0.5).float()
    pose = torch.tensor([0.5, -0.25, 0.3])
    direct = m.probability(lat, cnt, pose, q_lat, q_cnt)
    target = m.target_features(q_lat[None], q_cnt[None])
    assert m.probability(lat, cnt, pose, None, None, target=target) == direct
    batch = (torch.randn(2, 32, n, n), torch.ones(2, n, n), torch.randn(2, 32, n, n), (torch.rand(2, n, n) > 0.5).float())
    corr = m.correlation(*batch)
    assert torch.equal(m(*batch, corr), m(*batch))  # training passes the cached correlation
    with pytest.raises(ValueError):
        m.probability(lat, cnt, pose, None, None)
    with pytest.raises(ValueError):
        m(batch[0], batch[1], None, None, target=m.target_features(batch[2], batch[3], rotated=False))

    fn = stop_prob_from_stopper(m)
    state, query = MapState(lat, cnt), QueryMap(q_lat.clone(), q_cnt.clone())
    agent_pose = Pose2D(0.5, -0.25, 0.3)
    first = fn(state, agent_pose, query)
    assert first == m.probability(lat, cnt, torch.tensor(agent_pose.as_array(), dtype=lat.dtype), q_lat, q_cnt)
    assert fn(state, agent_pose, query) == first  # cached target
    query.latents.mul_(-1.0)  # changed in place: recomputed
    assert fn(state, agent_pose, query) == m.probability(lat, cnt, torch.tensor(agent_pose.as_array()), -q_lat, q_cnt)
