"""Side-by-side comparison of evaluated agents on the episodes they share (the paper's ablation / baseline table).

``python -m rnr_viz.tasks.compare NAME=PATH.episodes.jsonl[,PATH ...] [NAME=PATH ...] [--out FILE.md]``

A run may be given as several comma-separated files (e.g. an ablation run in two halves by ``--ids-file``): their
rows are merged, the last file winning for an episode id present in more than one.

Each run's per-episode rows (written by ``python -m rnr_viz.eval``) are restricted to the episode ids present in
**every** run, so the rows compare the same episodes; per path type (straight / curved / overall): n, SR with its 95 %
Wilson interval and SPL, under the NRNS and the Habitat rule, and for each run after the first the paired
difference in SR to the first run, the discordant episodes (this run succeeds where the first fails: gained; the
reverse: lost) and the exact two-sided sign (McNemar) test p-value on them.
"""

import argparse
import math
from pathlib import Path

from rnr_viz.tasks.episodes import PATH_TYPES
from rnr_viz.tasks.runner import EpisodeResult, evaluate, format_table


def load_rows(*paths: Path) -> list[EpisodeResult]:
    """Rows of one run, from one or more per-episode JSONL files (last row wins per episode id, files in order)."""
    from rnr_viz.eval import read_results_jsonl

    rows = {r.episode_id: r for path in paths for r in read_results_jsonl(Path(path))}
    if not rows:
        raise ValueError(f"no episode rows in {', '.join(map(str, paths))}")
    return list(rows.values())


def common(runs: dict[str, list[EpisodeResult]]) -> dict[str, list[EpisodeResult]]:
    """Each run restricted to the episode ids every run has (sorted by id)."""
    ids = set.intersection(*({r.episode_id for r in rows} for rows in runs.values()))
    if not ids:
        raise ValueError("the runs share no episode")
    return {k: sorted((r for r in rows if r.episode_id in ids), key=lambda r: r.episode_id) for k, rows in runs.items()}


def sign_test_p(gained: int, lost: int) -> float:
    """Exact two-sided binomial sign test on the discordant pairs: P(as extreme a split | p = 1/2); 1.0 for none."""
    n = gained + lost
    if n == 0:
        return 1.0
    k = min(gained, lost)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2 ** n
    return min(1.0, 2 * tail)


def format_p(p: float) -> str:
    """A p-value for a table: three decimals, or two significant figures below 0.001 (never a bare "0.000")."""
    return f"{p:.3f}" if p >= 0.001 else f"{p:.2g}"


def discordant(base: list[EpisodeResult], other: list[EpisodeResult]) -> tuple[int, int]:
    """(gained, lost) of ``other`` against ``base`` under the Habitat rule, pairing rows by episode id."""
    b = {r.episode_id: r.success_habitat > 0.5 for r in base}
    gained = lost = 0
    for r in other:
        if r.episode_id not in b:
            continue
        ok = r.success_habitat > 0.5
        gained += ok and not b[r.episode_id]
        lost += b[r.episode_id] and not ok
    return gained, lost


def _pct(x: float) -> str:
    return "-" if math.isnan(x) else f"{100 * x:.1f}"


def comparison_table(runs: dict[str, list[EpisodeResult]]) -> str:
    """One row per (run, path type with episodes): SR [95 % CI] / SPL for both rules, the SR difference to the first
    run, and the paired gained / lost episodes with the sign test."""
    shared = common(runs)
    base_name = next(iter(shared))
    base = evaluate(shared[base_name])
    rows = []
    for name, res in shared.items():
        s_all = evaluate(res)
        for group in [f"{p}_overall" for p in PATH_TYPES] + ["overall"]:
            ptype = group.replace("_overall", "")
            in_group = [r for r in res if group == "overall" or r.path_type == ptype]
            s = s_all[group]
            if s["n"] == 0:  # e.g. runs of curved episodes only: no empty straight rows of NaNs
                continue
            row = {"agent": name, "episodes": ptype, "n": int(s["n"])}
            for rule in ("nrns", "habitat"):
                row[f"SR {rule} [95% CI]"] = (f"{_pct(s[f'sr_{rule}'])} [{_pct(s[f'sr_{rule}_lo'])}, "
                                              f"{_pct(s[f'sr_{rule}_hi'])}]")
                row[f"SPL {rule}"] = _pct(s[f"spl_{rule}"])
            d = s["sr_habitat"] - base[group]["sr_habitat"]
            row[f"dSR habitat vs {base_name}"] = "-" if name == base_name else f"{100 * d:+.1f}"
            g, l = discordant(shared[base_name], in_group)
            row["gained / lost"] = "-" if name == base_name else f"{g} / {l}"
            row["sign test p"] = "-" if name == base_name else format_p(sign_test_p(g, l))
            rows.append(row)
    return format_table(rows)


def main(argv: list[str] | None = None) -> str:
    ap = argparse.ArgumentParser(prog="python -m rnr_viz.tasks.compare", description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="NAME=PATH[,PATH...] of per-episode JSONL files, merged per name "
                                            "(the first name is the reference)")
    ap.add_argument("--out", type=Path, default=None, help="also write the table (Markdown) here")
    a = ap.parse_args(argv)
    runs: dict[str, list[EpisodeResult]] = {}
    for spec in a.runs:
        if "=" not in spec:
            raise SystemExit(f"error: expected NAME=PATH, got {spec!r}")
        name, paths = spec.split("=", 1)
        files = [Path(p) for p in paths.split(",") if p]
        missing = [str(p) for p in files if not p.is_file()]
        if not files or missing:
            raise SystemExit(f"error: {', '.join(missing) or repr(spec)}: not found")
        runs[name] = load_rows(*files)
    table = comparison_table(runs)
    print(table)
    if a.out is not None:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(table + "\n")
    return table


if __name__ == "__main__":
    main()
