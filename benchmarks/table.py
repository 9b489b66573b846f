#!/usr/bin/env python3
"""Prints the Markdown table of benchmarks/RESULTS.md from a standard-benchmark folder.

    python3 benchmarks/table.py out/standard        # after: harvest-twin sweep benchmarks/standard.toml --out out/standard

One row per scenario (a point of the sweep): pooled success, collateral damage,
recall and precision with their 95 % Wilson intervals, localisation and height RMSE
over all matched pairs, and the two largest causes of lost harvest.
"""
import json
import pathlib
import sys


def rate(v, ci):
    return f"{100 * v:.1f} % [{100 * ci[0]:.0f}–{100 * ci[1]:.0f}]"


def mm(v):
    return "–" if v is None else f"{v:.2f}"


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    out = pathlib.Path(sys.argv[1])
    points = json.loads((out / "points.json").read_text())
    runs = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines() if line.strip()]
    wall = sum(r["wall_s"] for r in runs)
    print("| scenario | seeds | harvestable | success | collateral | recall | precision | localisation RMSE (mm) | height RMSE (mm) | largest losses |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for p in points:
        name = pathlib.Path(p["params"].get("scenario", p["key"])).stem
        h, q = p["harvest"], p["perception"]
        losses = sorted(((n, k) for k, n in h["losses"].items() if n > 0), key=lambda t: -t[0])[:2]
        lost = ", ".join(f"{k} {n}" for n, k in losses) or "none"
        print(
            f"| {name} | {p['seeds']} | {h['harvestable']} | {rate(h['success_rate'], h['success_ci95'])} | "
            f"{rate(h['collateral_damage_rate'], h['collateral_damage_ci95'])} | {rate(q['recall'], q['recall_ci95'])} | "
            f"{rate(q['precision'], q['precision_ci95'])} | {mm(q['localisation_rmse_mm'])} | {mm(q['height_rmse_mm'])} | {lost} |"
        )
    print(f"\n{len(runs)} runs, {wall / 60:.1f} run-minutes of wall time ({wall / max(len(runs), 1):.0f} s a run).")


if __name__ == "__main__":
    main()
