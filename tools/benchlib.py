"""Shared pieces of the benchmark scripts: the real data sets' paths and labels, Markdown tables, confusion
matrices."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SIL = ROOT / "tests" / "data" / "silhouettes" / "silhouettes_train.npz"
REAL = ROOT / "tests" / "data" / "real_hands"
SIL_NAMES = ["fist", "thumb", "pistol", "three", "four", "five", "peace"]
SIL_COUNT = [0, 1, 2, 3, 4, 5, 2]          # extended fingers of each silhouette class
POSTURE_OF_COUNT = {0: "grab", 1: "point", 5: "open"}  # real photos: class (fingers shown) -> posture


def table(headers, rows) -> str:
    cols = [[str(h)] + [str(r[i]) for r in rows] for i, h in enumerate(headers)]
    w = [max(len(x) for x in c) for c in cols]
    line = lambda vals: "| " + " | ".join(str(v).ljust(w[i]) for i, v in enumerate(vals)) + " |"  # noqa: E731
    return "\n".join([line(headers), "|" + "|".join("-" * (x + 2) for x in w) + "|"] + [line(r) for r in rows])


def confusion(labels, preds, row_names, col_names, title) -> str:
    m = np.zeros((len(row_names), len(col_names)), int)
    for a, b in zip(labels, preds):
        m[a, b] += 1
    rows = [[row_names[i]] + list(m[i]) for i in range(len(row_names))]
    return f"{title}\n" + table(["true \\ predicted"] + list(col_names), rows)


def read_labels(data: Path = REAL) -> list[dict]:
    """The real photos' labels.csv: file name, finger count (class "N-hand") and hand box (x0, y0, x1, y1)."""
    rows = []
    with open(data / "labels.csv", newline="") as fh:
        for r in csv.DictReader(fh):
            rows.append({"file": r["filename"], "count": int(r["class"].split("-")[0]),
                         "box": (int(r["xmin"]), int(r["ymin"]), int(r["xmax"]), int(r["ymax"]))})
    return rows
