"""Does comparing latents at the searched poses tell F_loc's peaks apart where the renders do not?

python benchmarks/diagnostics/loc_latent_choice.py RECORDS.jsonl[.gz]... OUT.jsonl      # features (resumable)
python benchmarks/diagnostics/loc_latent_choice.py --summary RECORDS.jsonl[.gz]... OUT.jsonl[.gz]  # rules compared
python benchmarks/diagnostics/loc_latent_choice.py --misses RECORDS.jsonl[.gz]... SHEET.png      # the shipped rule's
                                                                                                 # misses at 0.5 m

For every query of ``loc_choice.py``'s val records (the val split's cases, rebuilt from ``cache/trajectories``; a
record that does not match the cache stops the run), the query's m_trg (33 x 33 cells, camera at
the centre) is compared with the map resampled on the same 33 x 33 grid placed at each peak's searched pose (after
2 and after 4 stages): the mean cosine of the latents over the cells observed in both, and the fraction of the
query's observed cells that the map has observed. The summary replays choice rules that add ``-lambda * cosine``
to the render loss."""
import json
import sys
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from _shards import read_jsonl
from loc_choice import choose, err

from rnr_viz.benchmarks.localization import make_cases
from rnr_viz.geometry.camera import Intrinsics
from rnr_viz.model.query import QUERY_CELLS, embed_query
from rnr_viz.model.rnr_map import default_weights_path, load_checkpoint

torch.set_num_threads(1)


def crop_at(latents: torch.Tensor, counts: torch.Tensor, poses: np.ndarray, cell: float, n: int = QUERY_CELLS
            ) -> tuple[torch.Tensor, torch.Tensor]:
    """The map (D, Hm, Wm) and its observed mask sampled on the n x n query grid placed at each map-frame pose
    (x, z, yaw): (P, D, n, n), (P, n, n). Query cell (i, j) (centred; rows +Z, cols +X of the camera's frame) lands at
    the map-frame offset (cos a j + sin a i, -sin a j + cos a i) cells (query.py's rotation convention)."""
    D, Hm, Wm = latents.shape
    h = n // 2
    ii, jj = torch.meshgrid(torch.arange(-h, h + 1.0), torch.arange(-h, h + 1.0), indexing="ij")
    p = torch.as_tensor(poses, dtype=torch.float32)
    c, s = torch.cos(p[:, 2])[:, None, None], torch.sin(p[:, 2])[:, None, None]
    col = p[:, 0, None, None] / cell + Wm // 2 + c * jj + s * ii
    row = p[:, 1, None, None] / cell + Hm // 2 - s * jj + c * ii
    grid = torch.stack([col / (Wm - 1) * 2 - 1, row / (Hm - 1) * 2 - 1], -1)  # (P, n, n, 2)
    src = torch.cat([latents, (counts > 0).float()[None]], 0)[None].expand(len(p), -1, -1, -1)
    out = F.grid_sample(src, grid, mode="bilinear", padding_mode="zeros", align_corners=True)
    return out[:, :D], out[:, D]


def features(q_lat: torch.Tensor, q_obs: torch.Tensor, m_lat: torch.Tensor, m_obs: torch.Tensor) -> dict:
    both = (q_obs[None] > 0) & (m_obs > 0.5)  # (P, n, n)
    cos = F.cosine_similarity(q_lat[None], m_lat, dim=1, eps=1e-8)  # (P, n, n)
    nb = both.flatten(1).sum(1).clamp(min=1)
    return {"cos": ((cos * both).flatten(1).sum(1) / nb).tolist(),
            "overlap": (both.flatten(1).sum(1) / max(int((q_obs > 0).sum()), 1)).tolist()}


def main_features(records: list[str], out: str) -> None:
    recs = [x for r in records for x in read_jsonl(r)]
    done = set()
    if Path(out).exists():
        done = {(r["scene"], r["traj"], r["qi"]) for r in read_jsonl(out)}
    by_traj: dict[tuple[int, int], list[dict]] = {}
    for r in recs:
        if (r["scene"], r["traj"], r["qi"]) not in done:
            by_traj.setdefault((r["scene"], r["traj"]), []).append(r)
    model = load_checkpoint(default_weights_path()).eval()
    cell, md = model.cfg.map.cell_size, model.cfg.map.max_depth
    with open(out, "a") as f, torch.no_grad():
        for case in make_cases(model, 1000, "cache/trajectories", 0, "val"):
            todo = by_traj.get((case.scene, case.traj), [])
            for r in todo:
                qi = r["qi"]
                if not np.allclose(case.poses[qi], r["true"], atol=1e-4):
                    sys.exit(f"record {case.scene}/{case.traj}/{qi} does not match this trajectory cache")
                rgb = torch.from_numpy(case.rgb[qi]).permute(2, 0, 1).float()[None] / 255.0
                depth = torch.from_numpy(case.depth[qi])[None]
                K = Intrinsics.from_hfov(*depth.shape[1:])
                q_lat, q_cnt = embed_query(model.encode(rgb, depth), depth, K, QUERY_CELLS, cell, md)
                row = {k: r[k] for k in ("scene", "traj", "qi", "true")}
                for st in (2, 4):
                    poses = np.array([pk["stages"][st]["pose"] for pk in r["peaks"]])
                    m_lat, m_obs = crop_at(case.latents, case.counts, poses, cell)
                    row[f"s{st}"] = features(q_lat[0], q_cnt[0], m_lat, m_obs)
                tr = crop_at(case.latents, case.counts, np.array([r["true"]]), cell)
                row["true_feat"] = features(q_lat[0], q_cnt[0], *tr)
                f.write(json.dumps(row) + "\n")
                f.flush()


def main_summary(records: list[str], feats: str) -> None:
    recs = {(r["scene"], r["traj"], r["qi"]): r for rr in records for r in read_jsonl(rr)}
    fe = read_jsonl(feats)
    print(f"{len(fe)} queries")
    tc = np.array([x["true_feat"]["cos"][0] for x in fe])
    print(f"cosine at the true pose: median {np.median(tc):.3f}")
    for peaks in (3, 5):
        for lam in (0.0, 0.002, 0.005, 0.01, 0.02, 0.05, 1e3):
            for margin in (0.0, 0.1):
                e = []
                for x in fe:
                    r = recs[(x["scene"], x["traj"], x["qi"])]
                    loss = np.array([pk["stages"][2]["loss"] for pk in r["peaks"][:peaks]])
                    cos = np.array(x["s2"]["cos"][:peaks])
                    score = loss - lam * cos if lam < 1e3 else -cos
                    k = int(np.argmin(score))
                    if k and score[k] > score[0] - margin * abs(score[0]):
                        k = 0  # not clearly better than F_loc's own peak: keep it (the shipped rule's margin)
                    e.append(err(r["peaks"][k]["stages"][4]["pose"], r["true"]))
                e = np.array(e)
                print(f"peaks {peaks} lambda {lam:g} margin {margin}: {100 * (e < .25).mean():.1f} / "
                      f"{100 * (e < .5).mean():.1f} / {100 * (e < 1).mean():.1f} %")


def main_misses(records: list[str], sheet: str, cols: int = 6, most: int = 36) -> None:
    """A contact sheet of the queries the shipped rule places >= 0.5 m off (label: its error / the best searched
    peak's error, m)."""
    import cv2

    recs = {(r["scene"], r["traj"], r["qi"]): r for rr in records for r in read_jsonl(rr)}
    model = load_checkpoint(default_weights_path()).eval()
    tiles, n = [], 0
    for case in make_cases(model, 1000, "cache/trajectories", 0, "val"):
        for qi in case.q_idx:
            r = recs.get((case.scene, case.traj, int(qi)))
            if r is None:
                continue
            e = err(r["peaks"][choose(r, 3, 2, "12", 0.1)]["stages"][4]["pose"], r["true"])  # the shipped rule
            best = min(err(pk["stages"][4]["pose"], r["true"]) for pk in r["peaks"][:3])
            if e >= 0.5:
                n += 1
                if len(tiles) < most:
                    t = np.ascontiguousarray(case.rgb[qi][:, :, ::-1]).copy()
                    cv2.putText(t, f"{e:.1f}/{best:.1f}", (2, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 255, 255), 1)
                    tiles.append(t)
    if not tiles:
        sys.exit("no misses")
    while len(tiles) % cols:
        tiles.append(np.zeros_like(tiles[0]))
    cv2.imwrite(sheet, np.concatenate([np.concatenate(tiles[i:i + cols], 1) for i in range(0, len(tiles), cols)], 0),
                [cv2.IMWRITE_PNG_COMPRESSION, 9])
    print(f"{n} misses at 0.5 m of {len(recs)} queries; the first {min(n, most)} in {sheet}")


if __name__ == "__main__":
    if sys.argv[1] == "--misses":
        main_misses(sys.argv[2:-1], sys.argv[-1])
    elif sys.argv[1] == "--summary":
        main_summary(sys.argv[2:-1], sys.argv[-1])
    else:
        main_features(sys.argv[1:-1], sys.argv[-1])
