"""Benchmark of image-based localization (paper supp. D.2, Table loc_exp (b)): F_loc vs render-and-compare vs
image retrieval on the test split.

Per cached test trajectory (12 scenes x 10 trajectories x 60 steps) a few frames are held out as queries and all the
others are embedded into one map (origin = frame 0). Methods, each given that map / those recorded frames:

* **F_loc**: argmax cell of the heatmap and its heading (head and best-rotation read-outs); time = query encoding +
  F_loc, map given.
* **render-and-compare** (privileged, the paper's NICE-SLAM setting): every recorded pose of the map's frames is
  rendered by our decoder at ``--rc-res`` pixels; the pose with the lowest L1(rgb) + L1(depth/10) to the (resized)
  query wins. Renders are shared by a trajectory's queries; the reported time per query is the full cost
  (all renders + comparisons) a single query would pay.
* **retrieval**: ORB keypoints (cv2, 500 per image) matched with cross-checked Hamming brute force against every
  recorded frame; the frame with most matches (distance < 64) gives the pose.

Recall at 0.25 / 0.5 / 1 m of the position, heading within 20 deg, ms per query.
``python -m rnr_viz.bench localization [--queries 1000 --variant loc --rc-queries 1000 --threads 2]``.
"""

import argparse
import math
import time
from dataclasses import asdict, replace
from pathlib import Path

import cv2
import numpy as np
import torch

from rnr_viz.benchmarks._locbench import FIG_DIR, TrajectoryCase, build_case, example_figure, load_models, recall_rows
from rnr_viz.benchmarks.common import format_table, save_results
from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.model.localizer import Localizer, localize
from rnr_viz.model.rnr_map import MapState, RNRMap
from rnr_viz.model.verify import VerifyConfig, verify_peaks
from rnr_viz.training.loc_data import yaw_error


def make_cases(model: RNRMap, queries: int, data_root: str, seed: int, split: str = "test") -> list[TrajectoryCase]:
    """The split's trajectories with ceil(queries / trajectories) held-out queries each."""
    from rnr_viz.scene.splits import split_seeds
    from rnr_viz.training.data import load_trajectories

    scenes = [(s, load_trajectories(Path(data_root) / split / f"apt_{s}")) for s in split_seeds(split)]
    n_traj = sum(t.pose.shape[0] for _, t in scenes)
    per = max(1, math.ceil(queries / n_traj))
    rng = np.random.default_rng(seed)
    return [build_case(model, tr, s, t, per, rng) for s, tr in scenes for t in range(tr.pose.shape[0])]


def run_floc(loc: Localizer, model: RNRMap, case: TrajectoryCase, rgb: np.ndarray, depth: np.ndarray, qi: int,
             bf16: bool = False) -> dict:
    """Localize one query image against the case's map; error vs the query frame's true pose."""
    r = torch.from_numpy(rgb).permute(2, 0, 1).float() / 255.0
    t0 = time.perf_counter()
    res = localize(loc, model, case.latents, case.counts, r, torch.from_numpy(depth), bf16=bf16)
    ms = (time.perf_counter() - t0) * 1e3
    true = case.poses[qi]
    return {"err": float(np.hypot(res.xz[0] - true[0], res.xz[1] - true[1])), "ms": ms,
            "yaw_err": float(yaw_error(res.yaw, true[2])), "yaw_err_corr": float(yaw_error(res.yaw_corr, true[2])),
            "heat": res.heatmap, "pred_rc": res.cell, "true_rc": true[[1, 0]] / 0.25 + case.counts.shape[0] // 2}


def run_verified(loc: Localizer, model: RNRMap, case: TrajectoryCase, qi: int, cfg: VerifyConfig,
                 rgb: np.ndarray | None = None, depth: np.ndarray | None = None) -> dict:
    """F_loc and then render verification of its peaks (:func:`verify_peaks`) for one query (the recorded frame
    ``qi``, or ``rgb`` / ``depth`` given for it, e.g. with objects added); error vs frame ``qi``'s pose; ms for
    both."""
    r = torch.from_numpy(case.rgb[qi] if rgb is None else rgb).permute(2, 0, 1).float() / 255.0
    d = torch.from_numpy(case.depth[qi] if depth is None else depth)
    t0 = time.perf_counter()
    res = localize(loc, model, case.latents, case.counts, r, d)
    v = verify_peaks(model, MapState(case.latents, case.counts), res, r, d, cfg)
    ms = (time.perf_counter() - t0) * 1e3
    true = case.poses[qi]
    return {"err": float(np.hypot(v.xz[0] - true[0], v.xz[1] - true[1])), "ms": ms,
            "yaw_err": float(yaw_error(v.yaw, true[2])), "peak": v.peak}


@torch.no_grad()
def render_candidates(model: RNRMap, case: TrajectoryCase, res: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Decoder renders (rgb (M,res,res,3), depth (M,res,res)) of every recorded pose, and their total ms."""
    K = Intrinsics.from_hfov(res, res)
    from rnr_viz.model.rnr_map import MapState

    state = MapState(case.latents, case.counts)
    t0 = time.perf_counter()
    out = [model.render(state, torch.tensor(case.poses[i], dtype=torch.float32), K) for i in case.db_idx]
    ms = (time.perf_counter() - t0) * 1e3
    return np.stack([o[0].numpy() for o in out]), np.stack([o[1].numpy() for o in out]), ms


def render_and_compare(cands: tuple[np.ndarray, np.ndarray], rgb: np.ndarray, depth: np.ndarray) -> int:
    """Index (into db_idx) of the candidate render closest to the query (L1 rgb + L1 depth / 10, valid depth)."""
    res = cands[0].shape[1]
    q = cv2.resize(rgb, (res, res), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
    qd = cv2.resize(depth, (res, res), interpolation=cv2.INTER_NEAREST)
    valid = qd > 0
    cost = np.abs(cands[0] - q).mean((1, 2, 3)) + (np.abs(cands[1] - qd) * valid).sum((1, 2)) / max(valid.sum(), 1) / 10
    return int(np.argmin(cost))


class OrbRetrieval:
    """ORB image retrieval over a trajectory's recorded frames."""

    def __init__(self, images: np.ndarray) -> None:
        self.orb = cv2.ORB_create(500)
        self.matcher = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True)
        self.db = [self.describe(im) for im in images]

    def describe(self, rgb: np.ndarray) -> np.ndarray | None:
        return self.orb.detectAndCompute(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY), None)[1]

    def query(self, rgb: np.ndarray) -> int:
        d = self.describe(rgb)
        scores = [0 if d is None or e is None else sum(m.distance < 64 for m in self.matcher.match(d, e))
                  for e in self.db]
        return int(np.argmax(scores))


def _baselines(model: RNRMap, cases: list[TrajectoryCase], rc_queries: int, rc_res: int) -> list[dict]:
    rc_err, rc_yaw, rc_ms, rt_err, rt_yaw, rt_ms, done = [], [], [], [], [], [], 0
    for case in cases:
        ret = OrbRetrieval(case.rgb[case.db_idx])
        cands = render_candidates(model, case, rc_res) if done < rc_queries else None
        for qi in case.q_idx:
            t0 = time.perf_counter()
            j = ret.query(case.rgb[qi])
            rt_ms.append((time.perf_counter() - t0) * 1e3)
            p, true = case.poses[case.db_idx[j]], case.poses[qi]
            rt_err.append(np.hypot(*(p[:2] - true[:2])))
            rt_yaw.append(yaw_error(p[2], true[2]))
            if cands is not None and done < rc_queries:
                t0 = time.perf_counter()
                j = render_and_compare(cands[:2], case.rgb[qi], case.depth[qi])
                rc_ms.append(cands[2] + (time.perf_counter() - t0) * 1e3)
                p = case.poses[case.db_idx[j]]
                rc_err.append(np.hypot(*(p[:2] - true[:2])))
                rc_yaw.append(yaw_error(p[2], true[2]))
                done += 1
    rows = [recall_rows("retrieval (ORB, recorded frames)", np.array(rt_err), np.array(rt_yaw),
                        float(np.median(rt_ms)))]
    if rc_err:
        rows.append(recall_rows(f"render-and-compare ({rc_res}px, recorded poses)", np.array(rc_err),
                                np.array(rc_yaw), float(np.median(rc_ms))))
    return rows


def pick_examples(recs: list[dict], case_of: list[tuple[TrajectoryCase, int]], n: int = 4) -> list[dict]:
    """n successes (< 0.5 m) and n failures (largest errors) for the figure."""
    order = np.argsort([r["err"] for r in recs])
    ok = [i for i in order if recs[i]["err"] < 0.5][:n]
    bad = [i for i in order[::-1] if recs[i]["err"] >= 0.5][:n]
    out = []
    for label, ids in (("success", ok), ("failure", bad)):
        for i in ids:
            case, qi = case_of[i]
            out.append({**recs[i], "rgb": case.rgb[qi], "counts": case.counts.numpy(), "label": label})
    return out


def floc_rows(name: str, recs: list[dict]) -> list[dict]:
    """The two recall rows of one F_loc run (heading from the head, and from the best rotation), median ms."""
    err = np.array([r["err"] for r in recs])
    ms = float(np.median([r["ms"] for r in recs]))
    return [recall_rows(f"{name}, heading head)", err, np.array([r["yaw_err"] for r in recs]), ms),
            recall_rows(f"{name}, heading best rotation)", err, np.array([r["yaw_err_corr"] for r in recs]), ms)]


def parse_stages(text: str) -> tuple[tuple[float, float], ...]:
    """``'0.2:6,0.1:4'`` -> ((0.2, 6.0), (0.1, 4.0)); ``''`` -> () (argparse type of ``--refine-stages``)."""
    try:
        stages = tuple((float(a), float(b)) for a, b in (item.split(":") for item in text.split(",") if item.strip()))
        VerifyConfig(refine_stages=stages)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"expected 'STEP_M:YAW_DEG,...' with steps > 0, got {text!r} ({e})") from e
    return stages


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(prog="python -m rnr_viz.bench localization")
    ap.add_argument("--queries", type=int, default=1000, help="queries in total (spread over 120 test trajectories)")
    ap.add_argument("--variant", default="loc", choices=["loc", "nav"])
    ap.add_argument("--localizer", default="", help="F_loc checkpoint (default: shipped weights of --variant)")
    ap.add_argument("--autoencoder", default="", help="autoencoder checkpoint (default: shipped weights)")
    ap.add_argument("--rc-queries", type=int, default=1000, help="queries also run by render-and-compare")
    ap.add_argument("--rc-res", type=int, default=32, help="render-and-compare resolution, pixels")
    ap.add_argument("--no-baselines", action="store_true")
    ap.add_argument("--bf16", action="store_true",
                    help="also run F_loc with the opt-in bfloat16 query encoder and U-Nets (same queries, same run)")
    ap.add_argument("--verify-peaks", type=int, default=VerifyConfig.peaks,
                    help="also run F_loc + render verification of this many heatmap peaks (0: off)")
    ap.add_argument("--verify-res", type=int, default=VerifyConfig.resolution,
                    help="render verification image size (0: sampled full-resolution pixels)")
    ap.add_argument("--verify-margin", type=float, default=VerifyConfig.margin,
                    help="another peak replaces the first only when its loss is this fraction lower")
    ap.add_argument("--refine-stages", type=parse_stages, default=VerifyConfig.refine_stages,
                    help="pose search after the verification, 'STEP_M:YAW_DEG,...' coarse to fine ('' = none); "
                         "with any stages the table gets a second verification row, without the search")
    ap.add_argument("--refine-all", action=argparse.BooleanOptionalAction, default=VerifyConfig.refine_all,
                    help="search every peak's pose before choosing (else only the chosen one)")
    ap.add_argument("--choice-stages", type=int, default=VerifyConfig.choice_stages,
                    help="with --refine-all: search stages every peak runs before the choice")
    ap.add_argument("--refine-queries", type=int, default=0,
                    help="queries also run with the pose search: the first N (0: all; it costs ~1-3 s each)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (1 measured fastest on the shared 2 cores)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--data-root", default="cache/trajectories")
    ap.add_argument("--results-dir", default=None, help="JSON folder (default benchmarks/results)")
    ap.add_argument("--figure-dir", default=str(FIG_DIR))
    a = ap.parse_args(argv)
    if a.choice_stages < 0:
        ap.error(f"--choice-stages must be >= 0, got {a.choice_stages}")
    torch.set_num_threads(a.threads)
    model, loc, weights = load_models(a.autoencoder, a.localizer, a.variant, a.seed)
    cases = make_cases(model, a.queries, a.data_root, a.seed)
    case_of = [(case, int(qi)) for case in cases for qi in case.q_idx]
    recs = [run_floc(loc, model, case, case.rgb[qi], case.depth[qi], qi) for case, qi in case_of]
    rows = floc_rows(f"F_loc ({a.variant}", recs)
    same_cell = None
    if a.bf16:
        recs16 = [run_floc(loc, model, case, case.rgb[qi], case.depth[qi], qi, bf16=True) for case, qi in case_of]
        rows += floc_rows(f"F_loc ({a.variant}, bf16", recs16)
        same_cell = float(np.mean([tuple(x["pred_rc"]) == tuple(y["pred_rc"]) for x, y in zip(recs, recs16)]))
    verified = None
    if a.verify_peaks > 0:
        vcfg = VerifyConfig(peaks=a.verify_peaks, resolution=a.verify_res, margin=a.verify_margin, seed=a.seed,
                            refine_stages=(), refine_all=False)
        ver = [run_verified(loc, model, case, qi, vcfg) for case, qi in case_of]
        name = (f"F_loc ({a.variant}) + render verification ({vcfg.peaks} peaks x {len(vcfg.yaw_offsets_deg)} "
                f"headings, {vcfg.resolution or vcfg.pixels} {'px image' if vcfg.resolution else 'pixels'})")
        rows.append(recall_rows(name, np.array([v["err"] for v in ver]), np.array([v["yaw_err"] for v in ver]),
                                float(np.median([v["ms"] for v in ver]))))
        verified = {"config": asdict(vcfg), "other_peak_chosen": float(np.mean([v["peak"] > 0 for v in ver])),
                    "mean_ms": float(np.mean([v["ms"] for v in ver]))}
        if a.refine_stages:
            rcfg = replace(vcfg, refine_stages=a.refine_stages, refine_all=a.refine_all,
                           choice_stages=a.choice_stages)
            sub = case_of[: a.refine_queries] if a.refine_queries > 0 else case_of
            ref = [run_verified(loc, model, case, qi, rcfg) for case, qi in sub]
            rows.append(recall_rows(
                f"{name} + pose search ({len(rcfg.refine_stages)} stages, "
                f"{f'every peak {rcfg.choice_stages} before the choice' if rcfg.refine_all else 'chosen peak'}; "
                f"{len(sub)} queries)",
                np.array([v["err"] for v in ref]), np.array([v["yaw_err"] for v in ref]),
                float(np.median([v["ms"] for v in ref]))))
            if len(sub) < len(case_of):  # the same queries without the search, for the side-by-side
                rows.append(recall_rows(f"{name} (the same {len(sub)} queries)",
                                        np.array([v["err"] for v in ver[: len(sub)]]),
                                        np.array([v["yaw_err"] for v in ver[: len(sub)]]),
                                        float(np.median([v["ms"] for v in ver[: len(sub)]]))))
            verified["refined"] = {"config": asdict(rcfg), "queries": len(sub),
                                   "other_peak_chosen": float(np.mean([v["peak"] > 0 for v in ref])),
                                   "mean_ms": float(np.mean([v["ms"] for v in ref]))}
    if not a.no_baselines:
        rows += _baselines(model, cases, a.rc_queries, a.rc_res)
    fig = example_figure(pick_examples(recs, case_of), Path(a.figure_dir) / f"localization_{a.variant}.png",
                         f"F_loc ({a.variant}): query | heatmap (grey = observed, red = truth, blue = found)")
    table = format_table(rows)
    if same_cell is not None:
        table += f"\nbf16 rows: the same argmax cell as float32 for {100 * same_cell:.1f} % of the queries"
    extra = {"query_cell_observed": float(np.mean([c.counts[int(round(r["true_rc"][0])), int(round(r["true_rc"][1]))]
                                                    > 0 for r, (c, _) in zip(recs, case_of)])),
             "figure": str(fig), "bf16_same_cell_as_float32": same_cell, "verification": verified}
    save_results(f"localization_{a.variant}", {**vars(a), **weights}, {"rows": rows, **extra}, table,
                 a.results_dir)
    return {"rows": rows, **extra}
