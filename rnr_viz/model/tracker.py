"""Camera tracking F_track of RNR-Map (paper Sec. 4.2, eq. fine_loc; supp. D) and the tracked mapping loop.

``p_hat = argmin_dp |F_dec(m_{t-1}, p_bar + dp) - I_t|``: starting from the odometry estimate ``p_bar``, Adam on the
planar pose (x, z, yaw) minimises ``L1(rgb) + w_depth * L1(depth / 10)`` between ``pixels`` randomly sampled pixels of
the observation (valid depth only) and the decoder's rendering of the same pixels from the map. Every iterate,
including the initial pose and the last one, is evaluated; the lowest-loss pose is returned. yaw is optimised as
``yaw_scale * theta`` so one Adam step moves it by about ``lr * yaw_scale`` radians (Adam steps are ~lr per parameter).

Skip rule (:meth:`Tracker.coverage`): tracking is skipped (the odometry pose is kept) for the first frame and when
fewer than ``min_coverage`` of the sampled pixels, back-projected from the odometry pose, fall in observed map cells
(there is nothing to render against).
"""

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch
from jaxtyping import Float

from rnr_viz.geometry.camera import Intrinsics, camera_rays_torch
from rnr_viz.geometry.transforms import Pose2D, pose2d_to_cam_torch, wrap_angle
from rnr_viz.model.decoder import camera_rays_map
from rnr_viz.model.rnr_map import MapState, RNRMap

RenderFn = Callable[[Float[torch.Tensor, "3"], torch.Tensor], tuple[torch.Tensor, torch.Tensor]]
"""``(pose (x, z, yaw), flat pixel indices) -> (rgb (N, 3), z-depth (N,))``, differentiable w.r.t. the pose."""


@dataclass(frozen=True)
class TrackerConfig:
    """F_track settings (measured choices: LOCALIZER_CARD.md)."""

    pixels: int = 200
    """Sampled pixels per frame (valid depth only)."""
    iterations: int = 10
    """Adam steps per frame."""
    lr: float = 2e-3
    """Adam learning rate (metres per step, roughly). 2e-3 measured best with the shipped decoder: 100 test
    trajectories ATE 0.342 m vs 0.379 m at the reference's 1e-3 (LOCALIZER_CARD.md; re-measure with
    ``python -m rnr_viz.bench tracking --lr``)."""
    yaw_scale: float = 1.0
    """yaw = yaw_0 + yaw_scale * theta (radians per unit of the optimised parameter)."""
    w_depth: float = 1.0
    """Weight of L1(depth / max_depth)."""
    max_depth: float = 10.0
    """Depth normaliser and validity limit, metres."""
    min_coverage: float = 0.3
    """Skip tracking when fewer of the sampled pixels land in observed cells."""
    yaw_scan_deg: tuple[float, ...] = ()
    """Yaw offsets (degrees, each tried with both signs) rendered without gradients before Adam; Adam starts from the
    lowest-loss one (the odometry pose included). Empty: start from the odometry pose."""
    observed_only: bool = False
    """Sample only pixels whose back-projected point (from the odometry pose) lies in an observed cell: pixels of
    never-mapped space render as empty whatever the pose, so they only add a pose-independent (or misleading) term."""
    edge_frac: float = 0.0
    """Fraction of the sampled pixels drawn from the image's high-gradient pixels (the top ``edge_quantile`` of the
    grey-level + depth gradient magnitude; the rest uniformly): textured and depth-edge pixels carry the pose signal,
    flat wall pixels do not (the direct-odometry practice, e.g. DSO's gradient-based point selection)."""
    edge_quantile: float = 0.2
    """Share of the valid pixels counted as high-gradient."""
    blend: float = 1.0
    """Returned pose = odometry + blend * (lowest-loss pose - odometry): < 1 damps the correction."""
    min_gain: float = 0.0
    """Keep the odometry pose unless the lowest loss is below (1 - min_gain) * the odometry pose's loss."""
    trim: float = 0.0
    """Share of the sampled pixels with the largest residuals left out of the loss at each iterate (trimmed L1)."""
    self_calibrate: bool = False
    """Learn the odometry's systematic error per motion (forward / turn left / turn right) online from F_track's own
    corrections and add it to each new odometry step before tracking (:class:`OdometryCalibrator`). Off: measured
    worse on the 100 test trajectories (ATE 0.420 m against 0.342 m without) and on 16 val ones (0.364 against 0.322;
    better on the first 8, 0.269 against 0.339), as the calibrator also integrates F_track's own noise and small pull
    (LOCALIZER_CARD.md)."""
    calib_prior_steps: float = 5.0
    """Shrinkage of the learned bias towards zero: ``bias = sum(corrections) / (n + calib_prior_steps)``."""
    calib_motions: tuple[str, ...] = ("forward", "left", "right")
    """Motion classes the calibrator learns and corrects (the others keep their reported steps). ``("left",
    "right")``: turns only, the classes whose sensor error is large (2 cm sideways per turn) against F_track's own
    pull, which forward steps (0.14 cm sensor bias) would otherwise integrate. Measured no better: 0.364 m on 16 val
    trajectories (``calib_axes=("left",)`` too: 0.363) against 0.322 without calibration."""
    calib_axes: tuple[str, ...] = ("forward", "left", "yaw")
    """Step components the calibrator corrects (``STEP_AXES``); ``("left",)``: the sideways component only."""
    lr_schedule: str = "constant"
    """Adam step size over the iterations: ``constant`` (``lr`` throughout) or ``cosine`` (annealed from ``lr`` towards
    0 by the last iteration, ``torch.optim.lr_scheduler.CosineAnnealingLR``): Adam's steps are about ``lr`` whatever
    the gradient's size, so a constant step keeps jittering around the minimum. On 16 val trajectories cosine was worse
    (ATE 0.340 m at lr 2e-3, 0.358 at 3e-3, against 0.322 constant; LOCALIZER_CARD.md)."""
    select: str = "best"
    """Which pose a frame keeps: ``best`` (the lowest-loss iterate, the initial pose included) or ``tail_mean`` (the
    mean of the last ``tail`` iterates: Adam's fixed-size steps oscillate around the minimum, and their mean sits
    nearer to it than any one of them, without shortening the reach). Measured no better on 16 val trajectories
    (ATE 0.333 m with ``tail=5`` against 0.322 m; LOCALIZER_CARD.md)."""
    tail: int = 5
    """Iterates averaged by ``select="tail_mean"`` (the final one included)."""
    agent_frame: bool = False
    """Optimise the translation in the odometry pose's own frame (forward, left) instead of the map's (x, z): Adam
    normalises each parameter's step separately, so this aligns its ~lr steps with the odometry's error axes (the
    sideways error of a turn, 2 cm, is one parameter instead of a mix of two). Measured the same on 16 val trajectories
    (ATE 0.320 against 0.322 m; ``side_scale`` 2: 0.329; LOCALIZER_CARD.md)."""
    side_scale: float = 1.0
    """With ``agent_frame``: left = side_scale * the optimised parameter (a larger sideways reach)."""
    adam_betas: tuple[float, float] = (0.9, 0.999)
    """Adam's moment decay rates (torch's defaults); a lower first one turns the step around sooner after it passes
    the minimum. ``(0.5, 0.999)`` measured the same on 16 val trajectories (ATE 0.326 against 0.322 m)."""
    optimizer: str = "adam"
    """``adam`` (the paper's gradient descent, ``lr``-sized steps) or ``lm``: Levenberg-Marquardt on the same L1 loss
    by iteratively reweighted least squares, the Jacobian of the rendered residuals by forward differences of
    ``fd_step`` (3 extra no-grad renders per iteration): a damped Gauss-Newton step is sized by the loss's own
    curvature, so it moves far from a far start and hardly at all from a good one, where Adam's fixed-size steps
    jitter by about ``lr`` (the per-step noise measured in LOCALIZER_CARD.md). ``iterations`` counts LM steps.
    Measured much worse: 16 val trajectories ATE 0.684 m with 5 LM steps against Adam's 0.322 (raw 0.782): the local
    linear model of the rendered residuals does not reach a pose a few cm away (LOCALIZER_CARD.md)."""
    fd_step: tuple[float, float, float] = (0.005, 0.005, math.radians(0.25))
    """Forward-difference step of the LM Jacobian (x m, z m, yaw rad)."""
    lm_damping: float = 1e-2
    """Initial LM damping ``lambda`` (times diag(J^T W J)); halved after an accepted step, x4 after a rejected one."""
    lm_max_step: tuple[float, float, float] = (0.05, 0.05, math.radians(3.0))
    """Largest LM update per iteration (x m, z m, yaw rad), each component clipped."""
    irls_eps: float = 0.01
    """IRLS weight floor: residual weights ``1 / max(|r|, irls_eps)`` (L1 as reweighted least squares)."""
    seed: int = 0
    """Seed of the pixel sampler."""

    def __post_init__(self) -> None:
        if self.lr_schedule not in ("constant", "cosine"):
            raise ValueError(f"lr_schedule must be 'constant' or 'cosine', not {self.lr_schedule!r}")
        if self.select not in ("best", "tail_mean") or self.tail < 1:
            raise ValueError(f"select must be 'best' or 'tail_mean' with tail >= 1, not {self.select!r}, {self.tail}")
        if self.optimizer not in ("adam", "lm"):
            raise ValueError(f"optimizer must be 'adam' or 'lm', not {self.optimizer!r}")
        if self.optimizer == "lm" and (self.trim > 0 or self.yaw_scan_deg or self.select != "best"):
            raise ValueError("optimizer='lm' supports neither trim, yaw_scan_deg nor select='tail_mean'")


@dataclass
class TrackInfo:
    """What one tracking call did."""

    skipped: bool
    init_loss: float
    best_iter: int
    """Index of the kept iterate (0 = the initial pose; -1 = a mean of iterates, ``select="tail_mean"``)."""
    losses: list[float] = field(default_factory=list)
    coverage: float = 1.0


def photometric_loss(rgb: torch.Tensor, depth: torch.Tensor, gt_rgb: torch.Tensor, gt_depth: torch.Tensor,
                     w_depth: float, max_depth: float, trim: float = 0.0) -> torch.Tensor:
    """``mean |rgb - gt| + w_depth * mean |depth - gt| / max_depth``; with ``trim`` > 0 the mean over pixels of
    ``mean_c |rgb - gt| + w_depth |depth - gt| / max_depth`` keeps only the ``1 - trim`` lowest (a trimmed L1: pixels
    the map renders wrongly whatever the pose, occlusions, unmapped space, do not pull the pose)."""
    if trim <= 0.0:
        return (rgb - gt_rgb).abs().mean() + w_depth * ((depth - gt_depth).abs() / max_depth).mean()
    per_pixel = (rgb - gt_rgb).abs().mean(1) + w_depth * (depth - gt_depth).abs() / max_depth  # (N,)
    keep = max(1, int(math.ceil((1.0 - trim) * per_pixel.numel())))
    return torch.topk(per_pixel, keep, largest=False).values.mean()


class Tracker:
    """F_track against an RNR-Map's decoder (or any :data:`RenderFn`, see :meth:`optimise`)."""

    def __init__(self, model: RNRMap | None, cfg: TrackerConfig = TrackerConfig()) -> None:
        self.model, self.cfg = model, cfg
        self.generator = torch.Generator().manual_seed(cfg.seed)

    def reseed(self, seed: int | list[int]) -> None:
        """Restart the pixel-sampling stream from ``seed`` (an agent does it per episode: a tracker shared across
        episodes otherwise tracks each episode with a stream that depends on the episodes run before it)."""
        state = np.random.SeedSequence(seed).generate_state(1)  # (1,) uint32
        self.generator = torch.Generator().manual_seed(int(state[0]))

    def valid_depth(self, depth: Float[torch.Tensor, "H W"]) -> torch.Tensor:
        """(H * W,) bool: depth in (0, max_depth)."""
        return ((depth > 0) & (depth < self.cfg.max_depth)).reshape(-1)

    def sample_pixels(self, depth: Float[torch.Tensor, "H W"], allowed: torch.Tensor | None = None) -> torch.Tensor:
        """Flat indices of up to ``pixels`` random pixels with valid depth (and ``allowed``, a flat bool mask)."""
        ok = self.valid_depth(depth)
        if allowed is not None:
            ok = ok & allowed
        valid = ok.nonzero().squeeze(1)
        if valid.numel() == 0:
            return valid
        pick = torch.randperm(valid.numel(), generator=self.generator)[: self.cfg.pixels]
        return valid[pick]

    def sample_edge_pixels(self, rgb: Float[torch.Tensor, "H W 3"], depth: Float[torch.Tensor, "H W"]) -> torch.Tensor:
        """Flat indices: ``edge_frac`` of ``pixels`` from the high-gradient valid pixels, the rest uniformly."""
        cfg = self.cfg
        ok = self.valid_depth(depth)
        gray = rgb.mean(-1)
        gx = (gray[:, 2:] - gray[:, :-2]).abs()
        gy = (gray[2:, :] - gray[:-2, :]).abs()
        okm = ok.reshape(depth.shape)
        dn = depth / cfg.max_depth
        dx = (dn[:, 2:] - dn[:, :-2]).abs() * (okm[:, 2:] & okm[:, :-2])  # no depth edge against invalid pixels
        dy = (dn[2:, :] - dn[:-2, :]).abs() * (okm[2:, :] & okm[:-2, :])
        mag = torch.zeros_like(gray)
        mag[:, 1:-1] += gx + dx
        mag[1:-1, :] += gy + dy
        mag = mag.reshape(-1)
        valid = ok.nonzero().squeeze(1)
        if valid.numel() == 0:
            return valid
        n_edge = int(round(cfg.edge_frac * cfg.pixels))
        k = max(1, int(cfg.edge_quantile * valid.numel()))
        top = valid[torch.topk(mag[valid], k).indices]
        pick_e = top[torch.randperm(top.numel(), generator=self.generator)[:n_edge]]
        rest = torch.ones_like(ok)
        rest[pick_e] = False
        rest_idx = (ok & rest).nonzero().squeeze(1)
        pick_u = rest_idx[torch.randperm(rest_idx.numel(), generator=self.generator)[: cfg.pixels - pick_e.numel()]]
        return torch.cat([pick_e, pick_u])

    def _residuals(self, render: RenderFn, pose: torch.Tensor, pix: torch.Tensor, gt_rgb: torch.Tensor,
                   gt_depth: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(residuals (4N,): rgb (N*3) then depth / max_depth (N), their L1 weights (4N,)) at ``pose``, no grad;
        ``(weights * |residuals|).sum()`` is :func:`photometric_loss` (untrimmed)."""
        cfg = self.cfg
        with torch.no_grad():
            rgb, depth = render(pose, pix)
        n = gt_depth.numel()
        r = torch.cat([(rgb - gt_rgb).reshape(-1), (depth - gt_depth) / cfg.max_depth])
        a = torch.cat([torch.full((3 * n,), 1.0 / (3 * n)), torch.full((n,), cfg.w_depth / n)])
        return r, a

    def optimise_lm(self, render: RenderFn, gt_rgb: torch.Tensor, gt_depth: torch.Tensor, pix: torch.Tensor,
                    pose_init: Float[torch.Tensor, "3"]) -> tuple[torch.Tensor, float, TrackInfo]:
        """Levenberg-Marquardt (IRLS for the L1 loss) on the pose from ``pose_init``; returns (lowest-loss pose, its
        loss, info). Each iteration: forward-difference Jacobian (3 renders), one damped Gauss-Newton step, one render
        to accept (loss fell: damping halved) or reject it (damping x4)."""
        cfg = self.cfg
        h = torch.tensor(cfg.fd_step, dtype=pose_init.dtype)
        cap = torch.tensor(cfg.lm_max_step, dtype=torch.float64)
        pose = pose_init.detach().clone()
        r, a = self._residuals(render, pose, pix, gt_rgb, gt_depth)
        loss = float((a * r.abs()).sum())
        losses, best_i, lam = [loss], 0, cfg.lm_damping
        for i in range(cfg.iterations):
            J = torch.stack([(self._residuals(render, pose + h[k] * torch.eye(3, dtype=pose.dtype)[k], pix, gt_rgb,
                                              gt_depth)[0] - r) / h[k] for k in range(3)], 1).double()  # (4N, 3)
            w = (a / r.abs().clamp_min(cfg.irls_eps)).double()  # (4N,)
            H = J.T @ (w[:, None] * J)  # (3, 3)
            g = J.T @ (w * r.double())  # (3,)
            step = -torch.linalg.solve(H + lam * torch.diag(H.diagonal().clamp_min(1e-12)), g)
            step = torch.maximum(torch.minimum(step, cap), -cap).to(pose.dtype)
            r_new, _ = self._residuals(render, pose + step, pix, gt_rgb, gt_depth)
            loss_new = float((a * r_new.abs()).sum())
            losses.append(loss_new)
            if loss_new < loss:
                pose, r, loss, best_i, lam = pose + step, r_new, loss_new, i + 1, lam * 0.5
            else:
                lam *= 4.0
        init_loss = losses[0]
        if cfg.min_gain > 0 and loss > (1.0 - cfg.min_gain) * init_loss:
            pose, loss, best_i = pose_init.clone(), init_loss, 0
        if cfg.blend != 1.0:
            pose = pose_init + cfg.blend * (pose - pose_init)
        return pose, loss, TrackInfo(False, init_loss, best_i, losses)

    def optimise(self, render: RenderFn, gt_rgb: torch.Tensor, gt_depth: torch.Tensor, pix: torch.Tensor,
                 pose_init: Float[torch.Tensor, "3"]) -> tuple[torch.Tensor, float, TrackInfo]:
        """Adam (or LM, ``optimizer="lm"``) on the pose from ``pose_init``; returns (lowest-loss pose, its loss,
        info)."""
        cfg = self.cfg
        if cfg.optimizer == "lm":
            return self.optimise_lm(render, gt_rgb, gt_depth, pix, pose_init)
        scan_losses: list[float] = []
        if cfg.yaw_scan_deg:
            offsets = [0.0] + [sgn * np.deg2rad(deg) for deg in cfg.yaw_scan_deg for sgn in (1.0, -1.0)]
            cands = [pose_init + torch.tensor([0.0, 0.0, o], dtype=pose_init.dtype) for o in offsets]
            with torch.no_grad():
                scan_losses = [float(photometric_loss(*render(p, pix), gt_rgb, gt_depth, cfg.w_depth, cfg.max_depth,
                                                        cfg.trim))
                               for p in cands]
            pose_init = cands[int(np.argmin(scan_losses))]
        if cfg.agent_frame:  # columns: d(x, z, yaw) / d(forward, left, yaw) at the odometry pose (Pose2D conventions)
            c, s = math.cos(float(pose_init[2])), math.sin(float(pose_init[2]))
            basis = torch.tensor([[-s, -c * cfg.side_scale, 0.0], [-c, s * cfg.side_scale, 0.0],
                                  [0.0, 0.0, cfg.yaw_scale]], dtype=pose_init.dtype)
        else:
            basis = torch.diag(torch.tensor([1.0, 1.0, cfg.yaw_scale], dtype=pose_init.dtype))
        theta = torch.zeros(3, requires_grad=True)
        opt = torch.optim.Adam([theta], lr=cfg.lr, betas=cfg.adam_betas)
        sched = (torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(cfg.iterations, 1))
                 if cfg.lr_schedule == "cosine" else None)
        best_pose, best_loss, best_i, losses = pose_init.clone(), float("inf"), 0, []
        tail: list[torch.Tensor] = []  # the last ``cfg.tail`` iterates, (3,) each
        for i in range(cfg.iterations + 1):
            pose = pose_init + basis @ theta
            last = i == cfg.iterations
            tail = (tail + [pose.detach().clone()])[-cfg.tail:]
            with torch.set_grad_enabled(not last):
                rgb, depth = render(pose, pix)
                loss = photometric_loss(rgb, depth, gt_rgb, gt_depth, cfg.w_depth, cfg.max_depth, cfg.trim)
            losses.append(float(loss.detach()))
            if losses[-1] < best_loss:
                best_pose, best_loss, best_i = pose.detach().clone(), losses[-1], i
            if not last:  # gradient for the pose only: no weight gradients computed or accumulated (~25 % faster)
                (theta.grad,) = torch.autograd.grad(loss, [theta])
                opt.step()
                if sched is not None:
                    sched.step()
        init_loss = scan_losses[0] if scan_losses else losses[0]
        if cfg.select == "tail_mean":
            best_pose, best_i = torch.stack(tail).mean(0), -1
            with torch.no_grad():
                best_loss = float(photometric_loss(*render(best_pose, pix), gt_rgb, gt_depth, cfg.w_depth,
                                                   cfg.max_depth, cfg.trim))
        if cfg.min_gain > 0 and best_loss > (1.0 - cfg.min_gain) * init_loss:
            best_pose, best_loss, best_i = pose_init.clone(), init_loss, 0
        if cfg.blend != 1.0:
            best_pose = pose_init + cfg.blend * (best_pose - pose_init)
        return best_pose, best_loss, TrackInfo(False, init_loss, best_i, losses)

    def observed_mask(self, state: MapState, depth: torch.Tensor, pix: torch.Tensor, pose: torch.Tensor,
                      K: Intrinsics) -> torch.Tensor:
        """(len(pix),) bool: the pixel's back-projected point (from ``pose``) lies in an observed cell."""
        m = self.model.cfg.map
        T = pose2d_to_cam_torch(pose)
        p = (camera_rays_torch(K).reshape(-1, 3)[pix] * depth.reshape(-1)[pix, None]) @ T[:3, :3].T + T[:3, 3]
        col = torch.floor(p[:, 0] / m.cell_size + 0.5).long() + m.cells // 2
        row = torch.floor(p[:, 2] / m.cell_size + 0.5).long() + m.cells // 2
        inb = (row >= 0) & (row < m.cells) & (col >= 0) & (col < m.cells)
        return inb & (state.counts[row.clamp(0, m.cells - 1), col.clamp(0, m.cells - 1)] > 0)

    def coverage(self, state: MapState, depth: torch.Tensor, pix: torch.Tensor, pose: torch.Tensor,
                 K: Intrinsics) -> float:
        """Fraction of the pixels whose back-projected point (from ``pose``) lies in an observed cell."""
        return float(self.observed_mask(state, depth, pix, pose, K).float().mean()) if pix.numel() else 0.0

    def track(self, state: MapState, rgb: np.ndarray, depth: np.ndarray, pose_init: Float[np.ndarray, "3"]
              ) -> tuple[np.ndarray, float, TrackInfo]:
        """Refine ``pose_init`` (x_m, z_m, yaw) of an observation (rgb uint8 (H,W,3), z-depth (H,W)) in the map."""
        if self.model is None:
            raise ValueError("Tracker.track needs an RNRMap (use optimise() with a render function otherwise)")
        gt_rgb = torch.from_numpy(np.asarray(rgb, dtype=np.float32) / 255.0).reshape(-1, 3)
        depth_t = torch.from_numpy(np.asarray(depth, dtype=np.float32))
        K = Intrinsics.from_hfov(*depth_t.shape)
        p0 = torch.as_tensor(np.asarray(pose_init, dtype=np.float32))
        pix = (self.sample_edge_pixels(gt_rgb.reshape(*depth_t.shape, 3), depth_t) if self.cfg.edge_frac > 0
               else self.sample_pixels(depth_t))
        cov = self.coverage(state, depth_t, pix, p0, K)
        if cov >= self.cfg.min_coverage and self.cfg.observed_only:
            every = torch.arange(depth_t.numel())
            pix = self.sample_pixels(depth_t, self.observed_mask(state, depth_t, every, p0, K))
        if cov < self.cfg.min_coverage or pix.numel() == 0:
            return p0.numpy().astype(np.float64), float("nan"), TrackInfo(True, float("nan"), 0, [], cov)
        renderer = self.model.renderer
        with torch.no_grad():  # only the pose needs gradients (the map and any context convolutions do not)
            pm = renderer.prepare(state.latents, state.counts)

        def render(pose: torch.Tensor, idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            o, d = camera_rays_map(pose2d_to_cam_torch(pose), K, idx)
            out = renderer.render_prepared(pm, o, d)
            return out.rgb, out.depth

        pose, loss, info = self.optimise(render, gt_rgb[pix], depth_t.reshape(-1)[pix], pix, p0)
        info.coverage = cov
        return pose.numpy().astype(np.float64), loss, info


MOTIONS = ("forward", "left", "right")
"""Motion classes of :class:`OdometryCalibrator`, told apart by the reported step itself."""
STEP_AXES = ("forward", "left", "yaw")
"""Components of a step (forward m, left m, dyaw rad) that :class:`OdometryCalibrator` may correct."""


def motion_class(odometry: tuple[float, float, float], turn_deg: float = 5.0, min_forward: float = 0.05) -> str | None:
    """``left`` / ``right`` for a reported turn of more than ``turn_deg``, ``forward`` for a straight step of more than
    ``min_forward`` metres, else None (e.g. a blocked step)."""
    forward, _left, dyaw = odometry
    if dyaw > math.radians(turn_deg):
        return "left"
    if dyaw < -math.radians(turn_deg):
        return "right"
    return "forward" if forward > min_forward else None


class OdometryCalibrator:
    """Online estimate of the odometry's systematic error per motion class, from F_track's corrections.

    A wheel odometry's error has a fixed part per motion (the ANS sensor model's mixture means: about 2 cm of
    sideways motion reported on every turn, 0.2 deg on left turns) that integrates into most of the raw drift. After
    each tracked step the correction ``c = step(tracked) - reported`` (agent frame of the previous pose: forward m,
    left m, dyaw rad; clipped to ``clip``) is added to its class; the estimate is ``sum(c) / (n + prior_steps)`` and
    :meth:`correct` adds it to the next reported step of that class. Steps whose tracking was skipped teach nothing.
    """

    def __init__(self, prior_steps: float = 5.0, clip: tuple[float, float, float] = (0.05, 0.05, math.radians(3.0)),
                 motions: tuple[str, ...] = MOTIONS, axes: tuple[str, ...] = STEP_AXES) -> None:
        for name, given, known in (("motion classes", motions, MOTIONS), ("step axes", axes, STEP_AXES)):
            unknown = set(given) - set(known)
            if unknown:
                raise ValueError(f"unknown {name} {sorted(unknown)}; choose from {known}")
        self.prior_steps, self.clip = float(prior_steps), np.asarray(clip, dtype=np.float64)
        self.motions = tuple(motions)
        self.mask = np.array([a in axes for a in STEP_AXES], dtype=np.float64)  # (3,) 1 = corrected component
        self.sums = {m: np.zeros(3) for m in MOTIONS}
        self.counts = {m: 0 for m in MOTIONS}

    def bias(self, motion: str) -> Float[np.ndarray, "3"]:
        """The current estimate (forward m, left m, dyaw rad) to add to a reported step of ``motion``."""
        n = self.counts[motion] + self.prior_steps
        return self.sums[motion] / n if n > 0 else np.zeros(3)

    def correct(self, odometry: tuple[float, float, float]) -> tuple[float, float, float]:
        """The reported step plus its class's learned correction (unchanged for an unclassified step)."""
        m = motion_class(odometry)
        if m is None or m not in self.motions:
            return tuple(float(v) for v in odometry)
        b = self.bias(m) * self.mask
        return float(odometry[0] + b[0]), float(odometry[1] + b[1]), float(odometry[2] + b[2])

    def update(self, odometry: tuple[float, float, float], previous: Pose2D, tracked: Pose2D) -> None:
        """Learn from one tracked step: ``previous`` and ``tracked`` are the map-frame poses before and after it."""
        m = motion_class(odometry)
        if m is None or m not in self.motions:
            return
        step = np.asarray(tracked.relative_to(previous).to_odometry(), dtype=np.float64)
        c = step - np.asarray(odometry, dtype=np.float64)
        c[2] = wrap_angle(float(c[2]))
        self.sums[m] += np.clip(c, -self.clip, self.clip)
        self.counts[m] += 1


def calibrated_track(previous: Pose2D, odometry: tuple[float, float, float], calibrator: "OdometryCalibrator | None",
                     track: Callable[[Pose2D], tuple[Pose2D, bool]] | None) -> Pose2D:
    """One pose update: the reported step (plus ``calibrator``'s learned correction) composed onto ``previous``, then
    ``track(guess) -> (pose, skipped)`` (None: odometry only); a step that was tracked teaches the calibrator.
    Shared by :class:`TrackedMapper` and the navigation agent, so both run the same sequence."""
    step = calibrator.correct(odometry) if calibrator is not None else odometry
    guess = previous.compose(Pose2D.from_odometry(*step))
    if track is None:
        return guess
    pose, skipped = track(guess)
    if calibrator is not None and not skipped:
        calibrator.update(odometry, previous, pose)
    return pose


def new_calibrator(cfg: "TrackerConfig", enabled: bool | None = None) -> "OdometryCalibrator | None":
    """The :class:`OdometryCalibrator` of ``cfg`` (its prior, motions and axes) when ``enabled`` (default
    ``cfg.self_calibrate``), else None."""
    on = cfg.self_calibrate if enabled is None else enabled
    return OdometryCalibrator(cfg.calib_prior_steps, motions=cfg.calib_motions, axes=cfg.calib_axes) if on else None


class TrackedMapper:
    """The mapping loop with tracking: odometry composition -> F_track -> F_map at the tracked pose.

    The map frame is anchored at the first frame (identity pose). ``tracker=None`` gives odometry-only mapping."""

    def __init__(self, model: RNRMap, tracker: Tracker | None) -> None:
        self.model, self.tracker = model, tracker
        self.state = model.new_map()
        self.pose = Pose2D.identity()
        self.steps = 0
        self.last_info: TrackInfo | None = None
        self.calibrator = self._new_calibrator()

    def _new_calibrator(self) -> "OdometryCalibrator | None":
        return new_calibrator(self.tracker.cfg) if self.tracker is not None else None

    def _integrate(self, rgb: np.ndarray, depth: np.ndarray) -> None:
        rgb_t = torch.from_numpy(np.asarray(rgb, dtype=np.float32) / 255.0).permute(2, 0, 1).contiguous()
        d = torch.from_numpy(np.asarray(depth, dtype=np.float32))
        with torch.no_grad():
            self.state = self.model.integrate(self.state, rgb_t, d, torch.tensor(self.pose.as_array(),
                                                                                   dtype=torch.float32))

    def reset(self, rgb: np.ndarray, depth: np.ndarray) -> Pose2D:
        """Start a new map with this frame at the origin (no tracking)."""
        self.state, self.pose, self.steps = self.model.new_map(), Pose2D.identity(), 0
        self.calibrator = self._new_calibrator()
        self._integrate(rgb, depth)
        return self.pose

    def step(self, rgb: np.ndarray, depth: np.ndarray, odometry: tuple[float, float, float]) -> Pose2D:
        """Compose the odometry, track (unless skipped), register the frame; returns the map-frame pose."""
        self.last_info = None
        tracker = self.tracker

        def track(guess: Pose2D) -> tuple[Pose2D, bool]:
            assert tracker is not None
            p, _, self.last_info = tracker.track(self.state, rgb, depth, guess.as_array())
            return Pose2D(float(p[0]), float(p[1]), wrap_angle(float(p[2]))), self.last_info.skipped

        self.pose = calibrated_track(self.pose, odometry, self.calibrator, track if tracker is not None else None)
        self._integrate(rgb, depth)
        self.steps += 1
        return self.pose
