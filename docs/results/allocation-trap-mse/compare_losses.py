"""Huber against the squared TD error in the trap, paired over seeds: each condition's success in
docs/results/allocation-trap (Huber) and docs/results/allocation-trap-mse (MSE), the same seeds and
the same noise numbers; Newcombe's paired interval, McNemar's exact test, Holm over the nine rows.

    python docs/results/allocation-trap-mse/compare_losses.py
"""

import csv
from pathlib import Path

import numpy as np

from asrn.stats import format_estimate, holm_adjust, mcnemar_test, newcombe_paired_difference

RESULTS = Path(__file__).resolve().parents[1]
ROWS = [("asrn", 0.0)] + [(cond, c) for cond in ("asrn", "uniform") for c in (0.5, 1.0, 2.0, 4.0)]


def successes(folder: str) -> dict[tuple[str, float, int], bool]:
    with open(RESULTS / folder / "seeds.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    return {(r["condition"], float(r["amount"]), int(r["seed"])): r["success"] == "True" for r in rows}


def main() -> None:
    huber, mse = successes("allocation-trap"), successes("allocation-trap-mse")
    seeds = sorted({s for (_, _, s) in mse})
    table = []
    for cond, c in ROWS:
        x = np.array([huber[(cond, c, s)] for s in seeds])
        y = np.array([mse[(cond, c, s)] for s in seeds])
        table.append((cond if c else "none", c, x, y, newcombe_paired_difference(x, y), mcnemar_test(x, y)))
    adjusted = holm_adjust(np.array([row[5] for row in table]))
    print("| condition | c | Huber success | MSE success | Huber - MSE | discordant | McNemar p (Holm) |")
    print("|---|---|---|---|---|---|---|")
    for (name, c, x, y, d, p), a in zip(table, adjusted, strict=True):
        print(
            f"| {name} | {c:g} | {x.mean():.2f} | {y.mean():.2f} | {format_estimate(d)} "
            f"| {int(np.sum(x & ~y))} / {int(np.sum(~x & y))} | {p:.2g} ({a:.2g}) |"
        )


if __name__ == "__main__":
    main()
