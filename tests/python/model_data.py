"""Deterministic synthetic landmark tables for the score-model parity tests and benchmark.

The seven predictors of the paper (section III-A) with the paper's kind of correlation:
detections follows the detected spanned angle closely (R^2 about 0.95), track length and
detection area are the spanned angle times a range and a range squared, the possible spanned
angle bounds the detected one, and cr_x_detections is concentration_ratio * detections. The
label is an empirical probability (re-observed in k of 26 sessions), higher for the persistent
two thirds of the landmarks, so the predicted scores have two modes as in the paper's fig. 5.

Values depend on (n, seed and the options) only. CSV numbers are written with 17 significant
digits, so every reader parses the same binary64 values.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

PREDICTORS = [
    "detections",
    "spanned_angle",
    "track_length",
    "detection_area",
    "possible_spanned_angle",
    "concentration_ratio",
    "cr_x_detections",
]
DEFAULT_PREDICTORS = ["spanned_angle", "track_length", "detection_area", "cr_x_detections"]
DEFAULT_ALPHAS = [0.1, 0.5, 0.7, 0.9, 0.95, 0.99, 1.0]
SESSIONS = 26


def make_table(
    n: int,
    seed: int,
    *,
    nan_label_fraction: float = 0.0,
    constant: dict[str, float] | None = None,
    label_constant: float | None = None,
    labelled_count: int | None = None,
) -> dict[str, np.ndarray]:
    """Columns name -> array (label may hold NaN). `constant` overrides predictor columns with a
    constant; `label_constant` makes every known label that value; `labelled_count` keeps only
    that many labels (the rest NaN)."""
    rng = np.random.default_rng(seed)
    persistent = rng.random(n) < 0.65
    visibility = np.where(persistent, rng.beta(6.0, 1.5, n), rng.beta(1.2, 8.0, n))
    possible = rng.uniform(150.0, 300.0, n)
    spanned = possible * visibility * rng.uniform(0.7, 1.0, n)
    detections = np.maximum(1.0, np.round(spanned * 0.8 * np.exp(rng.normal(0.0, 0.12, n))))
    rng_range = rng.uniform(5.0, 30.0, n)
    arc = np.deg2rad(spanned)
    track = arc * rng_range * rng.uniform(0.8, 1.0, n)
    area = 0.5 * (rng_range * rng.uniform(0.8, 1.0, n)) ** 2 * arc
    cr = np.clip(rng.beta(2.0, 5.0, n) + 0.02, 0.02, 1.0)
    crx = cr * detections
    logit = -2.2 + 3.5 * visibility + 1.2 * persistent + 0.8 * cr + rng.normal(0.0, 0.5, n)
    p = 1.0 / (1.0 + np.exp(-logit))
    label = rng.binomial(SESSIONS, p) / SESSIONS
    cols = {
        "detections": detections,
        "spanned_angle": spanned,
        "track_length": track,
        "detection_area": area,
        "possible_spanned_angle": possible,
        "concentration_ratio": cr,
        "cr_x_detections": crx,
    }
    for name, value in (constant or {}).items():
        cols[name] = np.full(n, float(value))
    if label_constant is not None:
        label = np.full(n, float(label_constant))
    if nan_label_fraction > 0:
        label = label.copy()
        label[rng.random(n) < nan_label_fraction] = np.nan
    if labelled_count is not None:
        keep = rng.permutation(n)[:labelled_count]
        masked = np.full(n, np.nan)
        masked[keep] = label[keep]
        label = masked
    cols["label"] = label
    return cols


def fold_ids(n: int, k: int, seed: int) -> np.ndarray:
    """One fold id 0..k-1 per row (a seeded permutation mod k: fold sizes among the labelled
    rows differ by more than one when labels are missing, which exercises the weighting)."""
    return np.random.default_rng(seed + 7919).permutation(n) % k


def landmark_id(i: int) -> int:
    """The id written for row i (unsigned integers, not the row number)."""
    return 1000 + 3 * i


def _fmt(v: float) -> str:
    return repr(float(v))  # shortest repr that round-trips (<= 17 significant digits)


def write_csv(path: Path, cols: dict[str, np.ndarray], *, with_id: bool = True) -> None:
    """Header `id,<predictors...>,label`; a missing label is written alternately as an empty
    field and as `NaN` (both mean unlabelled)."""
    names = [c for c in PREDICTORS if c in cols]
    n = len(cols["label"])
    lines = [",".join((["id"] if with_id else []) + names + ["label"])]
    nan_seen = 0
    for i in range(n):
        row = [str(landmark_id(i))] if with_id else []
        row += [_fmt(cols[c][i]) for c in names]
        y = cols["label"][i]
        if math.isnan(y):
            row.append("" if nan_seen % 2 == 0 else "NaN")
            nan_seen += 1
        else:
            row.append(_fmt(y))
        lines.append(",".join(row))
    Path(path).write_text("\n".join(lines) + "\n")


def write_fold_ids(path: Path, folds: np.ndarray) -> None:
    Path(path).write_text("".join(f"{int(f)}\n" for f in folds))
