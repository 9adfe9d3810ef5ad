#!/usr/bin/env python3
"""Independent reference for `map_scorer model fit` (scikit-learn, scipy, numpy).

    model_reference.py CSV --fold-ids F [--folds K] [--alphas a,b,..] [--predictors a,b,..]
                       [--lambdas-from RUST.json] [--lambda-count 100] [--lambda-min-ratio 1e-4]
                       [--lambda L --alpha A] --json OUT

What it computes (the contract of tests/python/README.md, "Score model parity"):
- z-scores of each predictor over the labelled rows (mean, std with ddof=0; a constant column
  becomes all zeros, so its coefficient is 0);
- elastic net fits with sklearn.linear_model.ElasticNet (single point) and enet_path (CV path)
  at tol=1e-13, cyclic coordinate descent: sklearn's ElasticNet(alpha=lambda, l1_ratio=a) is
  exactly (1/2n)||y - b0 - Zb||^2 + lambda((1-a)/2 ||b||^2 + a||b||_1); point fits then take
  one exact step on sklearn's active set and signs (`polish`, kept only if it keeps the signs
  and does not worsen the KKT violation), so they are exact to rounding;
- per alpha the lambda path lambda_max = max_j |z_j.(y - ybar)| / (N max(a, 1e-3)) and
  `lambda_count` log-spaced values down to ratio*lambda_max (reported as `lambda_formula` and
  `lambda_max`; with --lambdas-from the curves are computed on the Rust JSON's lambdas instead);
- K-fold CV on the given fold ids, same folds for every alpha; the training rows are NOT
  re-standardised, the intercept is fitted on them (enet_path on the training rows centred by
  their own means, b0 = ybar_tr - xbar_tr.b); fold-size-weighted mse_mean and glmnet's mse_se;
- alpha with the lowest min mse_mean, lambda_min (largest lambda at the minimum), lambda_1se
  (largest lambda with mse_mean <= min + se_at_min); final fit at (alpha, lambda_1se);
- ridge (a = 0) and lasso (a = 1): the same CV and 1-SE rule, their lambda_1se and coefficients;
- scores of every row, R^2 on the labelled rows, scipy.stats.gaussian_kde of all scores with
  MATLAB ksdensity's bandwidth h = MAD/0.6745 * (4/(3N))^(1/5) (bw_method = h/std(ddof=1)),
  and the paper's threshold (lowest density between the two extreme peaks - 0.5 std(scores,
  ddof=1); null with fewer than two peaks) for information.

Extra diagnostics in the JSON: `objective` and `kkt_violation` of the final fit, `mse_folds`.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import warnings
from pathlib import Path

import numpy as np
from scipy.stats import gaussian_kde
from sklearn.exceptions import ConvergenceWarning
from sklearn.linear_model import ElasticNet, enet_path

DEFAULT_PREDICTORS = ["spanned_angle", "track_length", "detection_area", "cr_x_detections"]
DEFAULT_ALPHAS = [0.1, 0.5, 0.7, 0.9, 0.95, 0.99, 1.0]
TOL = 1e-13  # sklearn's criterion (see ElasticNet Notes); 1e-15 no longer converges reliably
MAX_ITER = 10**7
ALPHA_FLOOR = 1e-3
POLISH = True  # exact active-set step after sklearn's point fits (--no-polish: off)


# ---------------------------------------------------------------- input

def _num(s: str) -> float:
    s = s.strip()
    if s == "" or s.lower() in ("nan", "na", "null"):
        return math.nan
    return float(s)


def read_table(path: str | Path) -> tuple[list[str], dict[str, np.ndarray], list[str] | None]:
    """Header, numeric columns (name -> float array, '' / NaN -> nan), ids (or None)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header = [h.strip() for h in rows[0]]
    body = [r for r in rows[1:] if any(c.strip() for c in r)]
    cols: dict[str, np.ndarray] = {}
    ids = None
    for j, name in enumerate(header):
        if name == "id":
            ids = [r[j].strip() for r in body]
            if all(i.isdigit() for i in ids):
                ids = [int(i) for i in ids]
        else:
            cols[name] = np.array([_num(r[j]) if j < len(r) else math.nan for r in body])
    return header, cols, ids


def read_fold_ids(path: str | Path) -> np.ndarray:
    return np.array([int(line) for line in Path(path).read_text().split()], dtype=int)


# ---------------------------------------------------------------- model pieces

def standardise(X: np.ndarray, labelled: np.ndarray):
    """Mean and std (ddof=0) over the labelled rows; z-scores of all rows (constant -> 0)."""
    mean = X[labelled].mean(axis=0)
    std = X[labelled].std(axis=0, ddof=0)
    safe = np.where(std > 0, std, 1.0)
    Z = np.where(std > 0, (X - mean) / safe, 0.0)
    return mean, std, Z


def lambda_max(Z: np.ndarray, y: np.ndarray, a: float) -> float:
    return float(np.max(np.abs(Z.T @ (y - y.mean()))) / (len(y) * max(a, ALPHA_FLOOR)))


def lambda_path(lmax: float, count: int, ratio: float) -> np.ndarray:
    if count == 1:
        return np.array([lmax])
    return lmax * ratio ** (np.arange(count) / (count - 1))


def fit_point(Z: np.ndarray, y: np.ndarray, a: float, lam: float) -> tuple[float, np.ndarray]:
    """sklearn ElasticNet on (Z, y) with an intercept: (b0, b)."""
    if Z.shape[1] == 0:
        return float(y.mean()), np.zeros(0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # l1_ratio=0 "not reliable" warning
        warnings.simplefilter("error", ConvergenceWarning)
        m = ElasticNet(
            alpha=lam,
            l1_ratio=a,
            fit_intercept=True,
            precompute=False,
            tol=TOL,
            max_iter=MAX_ITER,
            selection="cyclic",
        ).fit(Z, y)
    b0, b = float(m.intercept_), np.asarray(m.coef_, dtype=float)
    return polish(Z, y, a, lam, b0, b) if POLISH else (b0, b)


def polish(Z, y, a, lam, b0, b):
    """One exact step on sklearn's support and signs: the KKT equalities on the active set A,
    (Zc_A'Zc_A/n + lam(1-a) I) b_A = Zc_A'yc/n - lam a sign(b_A), solved directly. Taken only
    if it keeps the signs and does not worsen the KKT violation; it removes sklearn's remaining
    ~1e-12 coordinate-descent error, which would otherwise show on tiny coefficients."""
    A = b != 0
    if not A.any():
        return b0, b
    n = len(y)
    xm, ym = Z.mean(axis=0), y.mean()
    Zc, yc = Z[:, A] - xm[A], y - ym
    G = Zc.T @ Zc / n + lam * (1 - a) * np.eye(int(A.sum()))
    try:
        bA = np.linalg.solve(G, Zc.T @ yc / n - lam * a * np.sign(b[A]))
    except np.linalg.LinAlgError:
        return b0, b
    if np.any(np.sign(bA) != np.sign(b[A])):
        return b0, b
    p = np.zeros_like(b)
    p[A] = bA
    p0 = float(ym - xm @ p)
    if kkt_violation(Z, y, a, lam, p0, p) > kkt_violation(Z, y, a, lam, b0, b):
        return b0, b
    return p0, p


def path_fit(Z: np.ndarray, y: np.ndarray, a: float, lambdas: np.ndarray):
    """enet_path with warm starts on the rows' own centring: (b0[nl], B[p, nl]) in the order of
    `lambdas` (which must be descending)."""
    lambdas = np.asarray(lambdas, dtype=float)
    assert np.all(np.diff(lambdas) < 0), "lambdas must be strictly descending"
    xm = Z.mean(axis=0)
    ym = y.mean()
    Xc = np.asfortranarray(Z - xm)
    yc = y - ym
    if Z.shape[1] == 0:
        return np.full(len(lambdas), ym), np.zeros((0, len(lambdas)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        warnings.simplefilter("error", ConvergenceWarning)
        _, coefs, _ = enet_path(
            Xc,
            yc,
            l1_ratio=a,
            alphas=lambdas,
            precompute=True,
            tol=TOL,
            max_iter=MAX_ITER,
            selection="cyclic",
        )
    b0 = ym - xm @ coefs
    return b0, coefs


def objective(Z, y, a, lam, b0, b) -> float:
    r = y - b0 - Z @ b
    return float(r @ r / (2 * len(y)) + lam * ((1 - a) / 2 * (b @ b) + a * np.abs(b).sum()))


def kkt_violation(Z, y, a, lam, b0, b) -> float:
    """Largest violation of the optimality conditions (subgradient), intercept included."""
    n = len(y)
    r = y - b0 - Z @ b
    g = -(Z.T @ r) / n + lam * (1 - a) * b
    viol = np.where(b != 0, np.abs(g + lam * a * np.sign(b)), np.maximum(0.0, np.abs(g) - lam * a))
    return float(max(np.max(viol, initial=0.0), abs(r.mean())))


def cv_curve(Z, y, folds, a, lambdas):
    """Per-fold held-out MSE along `lambdas`; fold-size-weighted mean and glmnet's SE."""
    ks = np.unique(folds)
    mse = np.empty((len(ks), len(lambdas)))
    w = np.empty(len(ks))
    for i, k in enumerate(ks):
        test = folds == k
        b0, B = path_fit(Z[~test], y[~test], a, lambdas)
        pred = b0[None, :] + Z[test] @ B
        mse[i] = np.mean((y[test][:, None] - pred) ** 2, axis=0)
        w[i] = test.sum()
    mean = (w[:, None] * mse).sum(axis=0) / w.sum()
    var = (w[:, None] * (mse - mean) ** 2).sum(axis=0) / w.sum()
    se = np.sqrt(var / (len(ks) - 1))
    return mean, se, mse


def one_se(lambdas, mean, se):
    """(index of lambda_min, index of lambda_1se); lambdas descending, so the first index
    reaching the minimum is the largest such lambda."""
    i_min = int(np.argmin(mean))
    i_1se = int(np.nonzero(mean <= mean[i_min] + se[i_min])[0][0])
    return i_min, i_1se


def matlab_bandwidth(x: np.ndarray) -> float | None:
    """ksdensity's default normal-kernel bandwidth; None when the scores have no spread."""
    n = len(x)
    mad = float(np.median(np.abs(x - np.median(x))))
    if mad > 0:
        return (mad / 0.6745) * (4.0 / (3.0 * n)) ** 0.2
    sd = float(np.std(x, ddof=1)) if n > 1 else 0.0
    if sd > 0:
        return 1.06 * sd * n ** -0.2
    return None


def kde(x: np.ndarray, h: float, grid: np.ndarray) -> np.ndarray:
    sd = float(np.std(x, ddof=1))
    return gaussian_kde(x, bw_method=h / sd)(grid)


def paper_threshold(grid: np.ndarray, dens: np.ndarray, scores: np.ndarray, factor: float = 0.5):
    """Lowest density between the first and the last local maximum, minus factor*std(scores)."""
    peaks = [i for i in range(1, len(dens) - 1) if dens[i] > dens[i - 1] and dens[i] >= dens[i + 1]]
    if len(peaks) < 2:
        return None
    lo, hi = peaks[0], peaks[-1]
    i = lo + int(np.argmin(dens[lo : hi + 1]))
    return float(grid[i] - factor * np.std(scores, ddof=1))


# ---------------------------------------------------------------- the whole command

def run(
    csv_path,
    *,
    predictors=None,
    alphas=None,
    fold_ids=None,
    folds=None,
    lambdas_from=None,
    lambda_count=100,
    lambda_min_ratio=1e-4,
    point=None,
    density_x=None,
):
    """Everything as a dict (JSON-ready). `point` = (lambda, alpha) for the single-fit mode;
    `lambdas_from` = the Rust JSON (dict) whose cv lambdas to use; `density_x` = grid to
    evaluate the density on (default 512 points over [min-3h, max+3h])."""
    predictors = list(predictors or DEFAULT_PREDICTORS)
    alphas = [float(a) for a in (alphas or DEFAULT_ALPHAS)]
    _, cols, ids = read_table(csv_path)
    y_all = cols["label"]
    labelled = ~np.isnan(y_all)
    X = np.column_stack([cols[p] for p in predictors]) if predictors else np.zeros((len(y_all), 0))
    mean, std, Z = standardise(X, labelled)
    Zl, y = Z[labelled], y_all[labelled]
    N = len(y)
    out: dict = {"predictors": predictors, "n_labelled": int(N)}
    if ids is not None:
        out["ids"] = ids

    def coef_obj(b):
        return {p: float(v) for p, v in zip(predictors, b)}

    if point is not None:
        lam, a = point
        b0, b = fit_point(Zl, y, a, lam)
        out.update(
            alpha=a,
            lambda_1se=lam,
            intercept=b0,
            coefficients=coef_obj(b),
            scores=(b0 + Z @ b).tolist(),
            cv=[],
            objective=objective(Zl, y, a, lam, b0, b),
            kkt_violation=kkt_violation(Zl, y, a, lam, b0, b),
            mean=coef_obj(mean),
            std=coef_obj(std),
        )
        return out

    folds_l = np.asarray(fold_ids)[labelled]
    K = int(folds) if folds else int(folds_l.max()) + 1
    assert set(np.unique(folds_l)) <= set(range(K)), "fold ids outside 0..K-1"
    rust_paths = {}
    if lambdas_from is not None:
        for entry in lambdas_from.get("cv", []):
            rust_paths[float(entry["alpha"])] = np.asarray(entry["lambda"], dtype=float)

    def rust_path_for(a):
        for ra, lam in rust_paths.items():
            if abs(ra - a) <= 1e-12:
                return lam
        return None

    def curve(a):
        lmax = lambda_max(Zl, y, a)
        formula = lambda_path(lmax, lambda_count, lambda_min_ratio)
        lam = rust_path_for(a)
        if lam is None:
            lam = formula
        m, s, per_fold = cv_curve(Zl, y, folds_l, a, lam)
        i_min, i_1se = one_se(lam, m, s)
        return {
            "alpha": a,
            "lambda": lam.tolist(),
            "mse_mean": m.tolist(),
            "mse_se": s.tolist(),
            "mse_folds": per_fold.tolist(),
            "lambda_max": lmax,
            "lambda_formula": formula.tolist(),
            "lambdas_from_rust": rust_path_for(a) is not None,
            "i_min": i_min,
            "i_1se": i_1se,
            "lambda_min": float(lam[i_min]),
            "lambda_1se": float(lam[i_1se]),
            "mse_min": float(m[i_min]),
        }

    cv = [curve(a) for a in alphas]
    best = min(range(len(cv)), key=lambda i: (cv[i]["mse_min"], i))
    a = cv[best]["alpha"]
    lam = cv[best]["lambda_1se"]
    b0, b = fit_point(Zl, y, a, lam)
    fitted = b0 + Zl @ b
    ss_res = float(((y - fitted) ** 2).sum())
    ss_tot = float(((y - y.mean()) ** 2).sum())
    scores = b0 + Z @ b

    extremes = {}
    for name, ea in (("ridge", 0.0), ("lasso", 1.0)):
        c = next((c for c in cv if c["alpha"] == ea), None) or curve(ea)
        eb0, eb = fit_point(Zl, y, ea, c["lambda_1se"])
        extremes[name] = {
            "alpha": ea,
            "lambda_1se": c["lambda_1se"],
            "lambda_min": c["lambda_min"],
            "intercept": eb0,
            "coefficients": coef_obj(eb),
        }

    h = matlab_bandwidth(scores)
    if h is None:
        density = {"x": [], "y": [], "bandwidth": None}
        threshold = None
    else:
        grid = (
            np.asarray(density_x, dtype=float)
            if density_x is not None
            else np.linspace(scores.min() - 3 * h, scores.max() + 3 * h, 512)
        )
        dens = kde(scores, h, grid)
        density = {"x": grid.tolist(), "y": dens.tolist(), "bandwidth": h}
        threshold = paper_threshold(grid, dens, scores)
    kept = [True] * len(scores) if threshold is None else (scores >= threshold).tolist()

    out.update(
        alpha=a,
        lambda_min=cv[best]["lambda_min"],
        lambda_1se=lam,
        intercept=b0,
        coefficients=coef_obj(b),
        coefficients_original=coef_obj(np.where(std > 0, b / np.where(std > 0, std, 1.0), 0.0)),
        mean=coef_obj(mean),
        std=coef_obj(std),
        r_squared=1.0 - ss_res / ss_tot if ss_tot > 0 else None,
        cv=cv,
        ridge=extremes["ridge"],
        lasso=extremes["lasso"],
        scores=scores.tolist(),
        kept=kept,
        threshold=threshold,
        density=density,
        folds=K,
        objective=objective(Zl, y, a, lam, b0, b),
        kkt_violation=kkt_violation(Zl, y, a, lam, b0, b),
    )
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("csv")
    ap.add_argument("--fold-ids")
    ap.add_argument("--folds", type=int)
    ap.add_argument("--alphas")
    ap.add_argument("--predictors")
    ap.add_argument("--lambdas-from")
    ap.add_argument("--lambda-count", type=int, default=100)
    ap.add_argument("--lambda-min-ratio", type=float, default=1e-4)
    ap.add_argument("--lambda", dest="lam", type=float)
    ap.add_argument("--alpha", type=float)
    ap.add_argument("--density-x-from", help="evaluate the density on this JSON's density.x")
    ap.add_argument("--no-polish", action="store_true", help="sklearn's point fits as they are")
    ap.add_argument("--json", required=True)
    args = ap.parse_args(argv)
    global POLISH
    POLISH = not args.no_polish
    if (args.lam is None) != (args.alpha is None):
        ap.error("--lambda and --alpha go together")
    if args.lam is None and not args.fold_ids:
        ap.error("--fold-ids is needed for cross-validation")
    split = lambda s: [t.strip() for t in s.split(",") if t.strip()] if s else None  # noqa: E731
    rust = json.loads(Path(args.lambdas_from).read_text()) if args.lambdas_from else None
    dx = None
    if args.density_x_from:
        dx = json.loads(Path(args.density_x_from).read_text())["density"]["x"]
    out = run(
        args.csv,
        predictors=split(args.predictors),
        alphas=[float(a) for a in split(args.alphas)] if args.alphas else None,
        fold_ids=read_fold_ids(args.fold_ids) if args.fold_ids else None,
        folds=args.folds,
        lambdas_from=rust,
        lambda_count=args.lambda_count,
        lambda_min_ratio=args.lambda_min_ratio,
        point=(args.lam, args.alpha) if args.lam is not None else None,
        density_x=dx,
    )
    Path(args.json).write_text(json.dumps(out, allow_nan=False) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
