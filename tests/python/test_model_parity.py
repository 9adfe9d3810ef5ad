"""Parity of `map_scorer model fit` with an independent scikit-learn/scipy reference.

Runs the Rust binary named by MAP_SCORER_BIN (e.g. target/debug/map_scorer; unset: the Rust
comparisons are skipped) and tests/python/model_reference.py on deterministic data sets
(model_data.py) written to a temporary directory, with the same fold ids for both. See
tests/python/README.md, "Score model parity", for what is compared and at which tolerance.

    MAP_SCORER_BIN=target/debug/map_scorer .cache/venv/tools/bin/python -m pytest -q \
        tests/python/test_model_parity.py
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import model_data as md  # noqa: E402
import model_reference as mr  # noqa: E402

BIN = os.environ.get("MAP_SCORER_BIN")
needs_rust = pytest.mark.skipif(
    not BIN,
    reason="MAP_SCORER_BIN is not set (path of a map_scorer binary with `model fit`, "
    "e.g. MAP_SCORER_BIN=target/debug/map_scorer): Rust parity not checked",
)
REFERENCE = HERE / "model_reference.py"
K = 10
RTOL = 1e-6  # coefficients, intercepts, CV curves, scores, R^2
ZERO_ATOL = 1e-9  # a coefficient the reference sets to (numerically) zero
KDE_RTOL = 1e-9  # density values and bandwidth (same scores on both sides)
PATH_RTOL = 1e-9  # lambda path against the closed formula

# name -> data set; `predictors` is passed as --predictors
DATASETS = {
    # the default predictors, 300 rows, 10% unlabelled (empty and NaN label fields)
    "small300": dict(n=300, seed=3, nan_label_fraction=0.1, predictors=md.DEFAULT_PREDICTORS),
    # all seven predictors (detections ~ spanned_angle at R^2 0.96), 2000 rows
    "all7_2000": dict(n=2000, seed=2, nan_label_fraction=0.1, predictors=md.PREDICTORS),
    # a constant predictor among the others (std 0 -> coefficient 0)
    "const300": dict(
        n=300,
        seed=1,
        nan_label_fraction=0.1,
        predictors=["spanned_angle", "track_length", "possible_spanned_angle", "cr_x_detections"],
        constant={"possible_spanned_angle": 360.0},
    ),
}
# degenerate inputs: the command must still exit 0 with finite scores (score = label where known)
FALLBACKS = {
    "fewer_labelled_than_folds": dict(n=300, seed=4, labelled_count=K - 3, predictors=md.DEFAULT_PREDICTORS),
    "all_labels_equal": dict(n=300, seed=5, nan_label_fraction=0.1, label_constant=0.5, predictors=md.DEFAULT_PREDICTORS),
    "no_usable_predictor": dict(
        n=300,
        seed=6,
        nan_label_fraction=0.1,
        predictors=["possible_spanned_angle", "concentration_ratio"],
        constant={"possible_spanned_angle": 360.0, "concentration_ratio": 0.25},
    ),
}
# (alpha, lambda as a fraction of that alpha's lambda_max); fractions > 1 give all-zero models
POINTS = [(1.0, 0.5), (1.0, 0.02), (1.0, 1e-4), (1.0, 1.5), (0.1, 0.3), (0.1, 1e-3), (0.1, 2.0), (0.5, 0.05), (0.99, 0.01)]


# ---------------------------------------------------------------- helpers

def close(got, exp, rtol=RTOL, zero=ZERO_ATOL) -> bool:
    if got is None or exp is None:
        return got is None and exp is None
    got, exp = float(got), float(exp)
    if not (math.isfinite(got) and math.isfinite(exp)):
        return False
    if abs(exp) <= zero and abs(got) <= zero:
        return True
    return abs(got - exp) <= rtol * abs(exp)


def check_scalar(ds, what, got, exp, rtol=RTOL):
    assert close(got, exp, rtol), f"[{ds}] {what}: expected {exp!r}, got {got!r} (rtol {rtol:g})"


def check_array(ds, what, got, exp, rtol=RTOL):
    got = np.asarray([math.nan if v is None else v for v in got], dtype=float)
    exp = np.asarray(exp, dtype=float)
    assert got.shape == exp.shape, f"[{ds}] {what}: length {got.shape} != expected {exp.shape}"
    bad = [i for i in range(len(exp)) if not close(got[i], exp[i], rtol)]
    if bad:
        rel = np.abs(got - exp) / np.maximum(np.abs(exp), 1e-300)
        w = int(np.nanargmax(np.where(np.isfinite(rel), rel, np.inf)))
        raise AssertionError(
            f"[{ds}] {what}: {len(bad)}/{len(exp)} entries differ beyond rtol {rtol:g}; first at "
            f"[{bad[0]}]: expected {exp[bad[0]]!r}, got {got[bad[0]]!r}; worst at [{w}]: expected "
            f"{exp[w]!r}, got {got[w]!r} (rel {rel[w]:.3g})"
        )


def check_coefficients(ds, what, got, exp, predictors, rtol=RTOL, left_out=()):
    """Per-predictor comparison. `left_out`: constant predictors the Rust JSON's `warnings`
    names as left out; they may be absent (if present they are compared like the others)."""
    assert isinstance(got, dict), f"[{ds}] {what}: expected an object name->number, got {got!r}"
    missing = [p for p in predictors if p not in got and p not in left_out]
    assert not missing, f"[{ds}] {what}: predictors missing: {missing} (got keys {sorted(got)})"
    bad = [p for p in predictors if p in got and not close(got[p], exp[p], rtol)]
    assert not bad, f"[{ds}] {what}: " + "; ".join(
        f"{p}: expected {exp[p]!r}, got {got[p]!r}" for p in bad
    )


def model_diagnosis(Zl, y, a, lam, rust_b0, rust_b, ref_b0, ref_b):
    """Objective and KKT violation of both solutions: says which side is off."""
    ro = mr.objective(Zl, y, a, lam, rust_b0, rust_b)
    so = mr.objective(Zl, y, a, lam, ref_b0, ref_b)
    rk = mr.kkt_violation(Zl, y, a, lam, rust_b0, rust_b)
    sk = mr.kkt_violation(Zl, y, a, lam, ref_b0, ref_b)
    return (
        f" | diagnosis at alpha={a!r} lambda={lam!r}: objective rust {ro!r} vs sklearn {so!r} "
        f"(rust - sklearn = {ro - so:.3g}); KKT violation rust {rk:.3g}, sklearn {sk:.3g}"
    )


class Case:
    """One data set on disk: CSV, fold ids, and the standardised labelled design."""

    def __init__(self, name, spec, root: Path):
        self.name = name
        spec = dict(spec)
        self.predictors = spec.pop("predictors")
        self.table = md.make_table(**spec)
        self.dir = root / name
        self.dir.mkdir(parents=True, exist_ok=True)
        self.csv = self.dir / "landmarks.csv"
        self.folds_file = self.dir / "folds.txt"
        md.write_csv(self.csv, self.table)
        self.folds = md.fold_ids(spec["n"], K, spec["seed"])
        md.write_fold_ids(self.folds_file, self.folds)
        y = self.table["label"]
        self.labelled = ~np.isnan(y)
        X = np.column_stack([self.table[p] for p in self.predictors])
        self.mean, self.std, self.Z = mr.standardise(X, self.labelled)
        self.Zl, self.y = self.Z[self.labelled], y[self.labelled]
        self.constant = [p for p, sd in zip(self.predictors, self.std) if sd == 0]
        self._rust = {}
        self._ref = {}

    def rust(self, *extra, key="cv"):
        if key not in self._rust:
            out = self.dir / f"rust_{key}.json"
            # The reference implements the paper's selection rule (Berrio et al.), not the robust default.
            cmd = [BIN, "model", "fit", "--csv", str(self.csv), "--predictors", ",".join(self.predictors),
                   "--selection-rule", "paper"]
            if key == "cv":  # single-fit mode (--lambda/--alpha) needs no folds
                cmd += ["--folds", str(K), "--fold-ids", str(self.folds_file)]
            cmd += [*extra, "--json", str(out)]
            p = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
            assert p.returncode == 0, (
                f"[{self.name}] map_scorer model fit exited {p.returncode}: {' '.join(cmd)}\n"
                f"stderr: {p.stderr[-3000:]}"
            )
            self._rust[key] = json.loads(out.read_text())
        return self._rust[key]

    def left_out(self, r):
        """The constant predictors that Rust's JSON `warnings` says it left out (a constant
        predictor has no effect on the fit: leaving it out or giving it 0 are both fine)."""
        warnings = " ".join(str(w) for w in r.get("warnings", []))
        return [p for p in self.constant if p in warnings and "left out" in warnings]

    def reference(self):
        if "cv" not in self._ref:
            rust_json = self.dir / "rust_cv.json"
            self.rust()
            out = self.dir / "reference.json"
            cmd = [sys.executable, str(REFERENCE), str(self.csv), "--fold-ids", str(self.folds_file),
                   "--folds", str(K), "--predictors", ",".join(self.predictors),
                   "--lambdas-from", str(rust_json), "--json", str(out)]
            if self._rust["cv"].get("density", {}).get("x"):
                cmd[-2:-2] = ["--density-x-from", str(rust_json)]
            p = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
            assert p.returncode == 0, f"[{self.name}] reference failed: {p.stderr[-3000:]}"
            self._ref["cv"] = json.loads(out.read_text())
        return self._ref["cv"]


@pytest.fixture(scope="session")
def cases(tmp_path_factory):
    root = tmp_path_factory.mktemp("model_parity")
    made = {}

    def get(name):
        if name not in made:
            spec = DATASETS.get(name) or FALLBACKS[name]
            made[name] = Case(name, spec, root)
        return made[name]

    return get


# ---------------------------------------------------------------- the reference alone (no Rust)

def _active_set_solution(Zl, y, a, lam, b):
    """Closed-form solution on the active set and signs of `b` (KKT equalities)."""
    A = b != 0
    n = len(y)
    Zc, yc = Zl - Zl.mean(0), y - y.mean()
    G = Zc[:, A].T @ Zc[:, A] / n + lam * (1 - a) * np.eye(int(A.sum()))
    bA = np.linalg.solve(G, Zc[:, A].T @ yc / n - lam * a * np.sign(b[A]))
    out = np.zeros_like(b)
    out[A] = bA
    return y.mean() - Zl.mean(0) @ out, out


@pytest.mark.parametrize("name", ["small300", "all7_2000"])
def test_reference_is_exact(cases, name):
    """sklearn at tol=1e-13 (point fit and warm-started path) against the closed-form
    active-set solution: the reference itself is good to far better than RTOL."""
    c = cases(name)
    for a in md.DEFAULT_ALPHAS + [0.0]:
        lmax = mr.lambda_max(c.Zl, c.y, a)
        lams = mr.lambda_path(lmax, 100, 1e-4)
        pb0, B = mr.path_fit(c.Zl, c.y, a, lams)
        for i in (0, 10, 40, 70, 99):
            b0, b = mr.fit_point(c.Zl, c.y, a, lams[i])
            e0, e = _active_set_solution(c.Zl, c.y, a, lams[i], b)
            assert mr.kkt_violation(c.Zl, c.y, a, lams[i], b0, b) < 1e-10, f"[{name}] reference KKT a={a} i={i}"
            for j, p in enumerate(c.predictors):
                # point fits (polished) exact to rounding; path fits to ~1e-12 absolute
                assert abs(b[j] - e[j]) <= 1e-13 + 1e-10 * abs(e[j]), f"[{name}] reference point fit {p} a={a} i={i}: {b[j]!r} vs exact {e[j]!r}"
                assert abs(B[j, i] - e[j]) <= 1e-11 + 1e-9 * abs(e[j]), f"[{name}] reference path fit {p} a={a} i={i}: {B[j, i]!r} vs exact {e[j]!r}"
            assert close(b0, e0, 1e-12), f"[{name}] reference intercept a={a} i={i}"


def test_reference_cli_and_bandwidth(tmp_path):
    t = md.make_table(200, 11, nan_label_fraction=0.1)
    md.write_csv(tmp_path / "t.csv", t)
    md.write_fold_ids(tmp_path / "f.txt", md.fold_ids(200, K, 11))
    subprocess.run([sys.executable, str(REFERENCE), str(tmp_path / "t.csv"), "--fold-ids", str(tmp_path / "f.txt"),
                    "--json", str(tmp_path / "o.json")], check=True)
    o = json.loads((tmp_path / "o.json").read_text())
    ds = "reference CLI, 200 rows"
    assert [c["alpha"] for c in o["cv"]] == md.DEFAULT_ALPHAS, f"[{ds}] cv alphas: {[c['alpha'] for c in o['cv']]}"
    assert all(len(c["lambda"]) == 100 and c["lambda"] == c["lambda_formula"] for c in o["cv"]), f"[{ds}] lambda paths"
    assert len(o["scores"]) == 200 and o["ids"][0] == md.landmark_id(0), f"[{ds}] scores/ids"
    # MATLAB's bandwidth by hand on a small sample: x = 0..4, median 2, MAD 1
    h = mr.matlab_bandwidth(np.arange(5.0))
    assert abs(h - (1 / 0.6745) * (4 / 15) ** 0.2) < 1e-15, f"[0..4] bandwidth {h!r}"
    h2 = mr.matlab_bandwidth(np.array([0.0, 0, 0, 1, 2]))
    assert abs(h2 - 1.06 * np.std([0, 0, 0, 1, 2], ddof=1) * 5 ** -0.2) < 1e-15, f"[MAD 0] bandwidth {h2!r}"
    assert mr.matlab_bandwidth(np.full(5, 0.3)) is None, "[constant] bandwidth: expected None"
    # gaussian_kde with that bandwidth is the plain normal-kernel average
    x = np.array([0.1, 0.4, 0.45, 0.9, 1.3])
    h = mr.matlab_bandwidth(x)
    g = np.linspace(-1, 2, 7)
    manual = np.exp(-0.5 * ((g[:, None] - x[None, :]) / h) ** 2).sum(1) / (len(x) * h * math.sqrt(2 * math.pi))
    assert np.allclose(mr.kde(x, h, g), manual, rtol=1e-12, atol=0), "[5 points] gaussian_kde vs the normal-kernel sum"


# ---------------------------------------------------------------- (a) fixed (alpha, lambda)

@needs_rust
@pytest.mark.parametrize("name", list(DATASETS))
@pytest.mark.parametrize("a,frac", POINTS, ids=[f"a{a}-l{f}" for a, f in POINTS])
def test_fixed_point(cases, name, a, frac):
    c = cases(name)
    lam = frac * mr.lambda_max(c.Zl, c.y, a)
    r = c.rust("--lambda", repr(lam), "--alpha", repr(a), key=f"point_{a}_{frac}")
    ds = f"{name} alpha={a} lambda={lam!r} ({frac} x lambda_max)"
    b0, b = mr.fit_point(c.Zl, c.y, a, lam)
    exp = {p: float(v) for p, v in zip(c.predictors, b)}
    check_scalar(ds, "alpha", r.get("alpha"), a, 1e-15)
    check_scalar(ds, "lambda_1se (= --lambda)", r.get("lambda_1se"), lam, 1e-15)
    assert r.get("cv") == [], f"[{ds}] cv: expected [] in single-fit mode, got {str(r.get('cv'))[:200]}"
    coefs = r.get("coefficients", {})
    diag = ""
    lo = c.left_out(r)
    if isinstance(coefs, dict) and all(p in coefs or p in lo for p in c.predictors):
        rb = np.array([coefs.get(p, 0.0) for p in c.predictors], dtype=float)
        diag = model_diagnosis(c.Zl, c.y, a, lam, float(r.get("intercept", math.nan)), rb, b0, b)
    try:
        check_coefficients(ds, "coefficients", coefs, exp, c.predictors, left_out=c.left_out(r))
        check_scalar(ds, "intercept", r.get("intercept"), b0)
    except AssertionError as e:
        raise AssertionError(str(e) + diag) from None
    check_array(ds, "scores", r.get("scores", []), b0 + c.Z @ b)


# ---------------------------------------------------------------- (b)+(d) cross-validation

@needs_rust
@pytest.mark.parametrize("name", list(DATASETS))
def test_standardisation(cases, name):
    c = cases(name)
    r = c.rust()
    lo = c.left_out(r)
    check_coefficients(name, "mean", r.get("mean"), dict(zip(c.predictors, c.mean)), c.predictors, 1e-12, lo)
    check_coefficients(name, "std (ddof=0)", r.get("std"), dict(zip(c.predictors, c.std)), c.predictors, 1e-12, lo)
    ids = [md.landmark_id(i) for i in range(len(c.table["label"]))]
    assert r.get("ids") == ids, f"[{name}] ids: expected {ids[:3]}... in row order, got {str(r.get('ids'))[:80]}"


@needs_rust
@pytest.mark.parametrize("name", list(DATASETS))
def test_lambda_paths(cases, name):
    c = cases(name)
    r = c.rust()
    cv = r.get("cv")
    assert isinstance(cv, list) and [e.get("alpha") for e in cv] == md.DEFAULT_ALPHAS, (
        f"[{name}] cv: expected one entry per alpha {md.DEFAULT_ALPHAS}, got alphas "
        f"{[e.get('alpha') for e in cv] if isinstance(cv, list) else cv!r}"
    )
    for e in cv:
        a = e["alpha"]
        lmax = mr.lambda_max(c.Zl, c.y, a)
        lam = e["lambda"]
        assert len(lam) == 100, f"[{name}] cv alpha={a} lambda: {len(lam)} values, expected 100"
        assert len(e["mse_mean"]) == len(lam) == len(e["mse_se"]), f"[{name}] cv alpha={a}: array lengths differ"
        assert all(x > y for x, y in zip(lam, lam[1:])), f"[{name}] cv alpha={a} lambda: not strictly descending"
        check_scalar(name, f"cv alpha={a} lambda[0] (lambda_max = max|z.(y-ybar)|/(N max(a,1e-3)))", lam[0], lmax, PATH_RTOL)
        check_array(name, f"cv alpha={a} lambda path vs log-spaced formula", lam, mr.lambda_path(lmax, 100, 1e-4), PATH_RTOL)


@needs_rust
@pytest.mark.parametrize("name", list(DATASETS))
def test_cv_curves(cases, name):
    c = cases(name)
    r, ref = c.rust(), c.reference()
    for e, f in zip(r["cv"], ref["cv"]):
        a = e["alpha"]
        assert f["alpha"] == a and f["lambdas_from_rust"], f"[{name}] reference did not use Rust's lambdas for alpha={a}"
        check_array(name, f"cv alpha={a} mse_mean", e["mse_mean"], f["mse_mean"])
        check_array(name, f"cv alpha={a} mse_se", e["mse_se"], f["mse_se"])


@needs_rust
@pytest.mark.parametrize("name", list(DATASETS))
def test_selection_and_final_model(cases, name):
    c = cases(name)
    r, ref = c.rust(), c.reference()
    mins = {f["alpha"]: f["mse_min"] for f in ref["cv"]}
    rmins = {e["alpha"]: min(e["mse_mean"]) for e in r["cv"]}
    assert r.get("alpha") == ref["alpha"], (
        f"[{name}] chosen alpha: expected {ref['alpha']!r}, got {r.get('alpha')!r}; min mse_mean per alpha: "
        f"reference {mins}, rust {rmins}"
    )
    best = next(f for f in ref["cv"] if f["alpha"] == ref["alpha"])
    check_scalar(name, f"lambda_min (index {best['i_min']})", r.get("lambda_min"), ref["lambda_min"], 1e-12)
    check_scalar(name, f"lambda_1se (index {best['i_1se']})", r.get("lambda_1se"), ref["lambda_1se"], 1e-12)
    a, lam = ref["alpha"], ref["lambda_1se"]
    b = np.array([ref["coefficients"][p] for p in c.predictors])
    coefs = r.get("coefficients", {})
    diag = ""
    lo = c.left_out(r)
    if isinstance(coefs, dict) and all(p in coefs or p in lo for p in c.predictors):
        rb = np.array([coefs.get(p, 0.0) for p in c.predictors], dtype=float)
        diag = model_diagnosis(c.Zl, c.y, a, lam, float(r.get("intercept", math.nan)), rb, ref["intercept"], b)
    try:
        check_coefficients(name, "final coefficients", coefs, ref["coefficients"], c.predictors, left_out=c.left_out(r))
        check_scalar(name, "final intercept", r.get("intercept"), ref["intercept"])
    except AssertionError as e:
        raise AssertionError(str(e) + diag) from None
    check_coefficients(name, "coefficients_original (= coefficient / std)", r.get("coefficients_original"),
                       ref["coefficients_original"], c.predictors, left_out=c.left_out(r))
    check_array(name, "scores (all rows, unlabelled included)", r.get("scores", []), ref["scores"])
    check_scalar(name, "r_squared", r.get("r_squared"), ref["r_squared"])


@needs_rust
@pytest.mark.parametrize("name", list(DATASETS))
def test_ridge_and_lasso(cases, name):
    """ridge = alpha 0 (path with lambda_max floored at a = 1e-3), lasso = alpha 1, each
    cross-validated on the same folds, coefficients at its own lambda_1se."""
    c = cases(name)
    r, ref = c.rust(), c.reference()
    for key in ("ridge", "lasso"):
        got, exp = r.get(key), ref[key]
        assert isinstance(got, dict), f"[{name}] {key}: expected an object, got {got!r}"
        check_scalar(name, f"{key}.lambda_1se", got.get("lambda_1se"), exp["lambda_1se"], 1e-9)
        check_coefficients(name, f"{key}.coefficients", got.get("coefficients"), exp["coefficients"], c.predictors,
                           left_out=c.left_out(r))


# ---------------------------------------------------------------- (c) density

@needs_rust
@pytest.mark.parametrize("name", list(DATASETS))
def test_density(cases, name):
    c = cases(name)
    r = c.rust()
    scores = np.asarray(r["scores"], dtype=float)
    d = r.get("density")
    assert isinstance(d, dict), f"[{name}] density: expected an object, got {d!r}"
    h = mr.matlab_bandwidth(scores)
    check_scalar(name, "density.bandwidth (MATLAB ksdensity: MAD/0.6745*(4/(3N))^(1/5))", d.get("bandwidth"), h, KDE_RTOL)
    x = np.asarray(d["x"], dtype=float)
    assert len(x) >= 512, f"[{name}] density.x: {len(x)} points, expected >= 512"
    assert np.all(np.diff(x) > 0), f"[{name}] density.x: not increasing"
    span = scores.max() - scores.min() + 6 * h
    for what, got, exp in (("density.x[0] (min - 3h)", x[0], scores.min() - 3 * h),
                           ("density.x[-1] (max + 3h)", x[-1], scores.max() + 3 * h)):
        assert abs(got - exp) <= 1e-9 * span, f"[{name}] {what}: expected {exp!r}, got {got!r}"
    check_array(name, "density.y vs scipy gaussian_kde(scores, bw_method=h/std(ddof=1)) at density.x",
                d["y"], mr.kde(scores, h, x), KDE_RTOL)


@needs_rust
@pytest.mark.parametrize("name", list(DATASETS))
def test_threshold_and_kept(cases, name):
    """kept follows threshold; threshold is the paper's rule as read in the reference (lowest
    density between the first and the last peak on density.x, minus 0.5 std(scores, ddof=1))."""
    c = cases(name)
    r = c.rust()
    scores = np.asarray(r["scores"], dtype=float)
    t, kept = r.get("threshold"), r.get("kept")
    assert isinstance(kept, list) and len(kept) == len(scores), f"[{name}] kept: expected {len(scores)} booleans"
    if t is None:
        assert all(kept), f"[{name}] kept: threshold is null but {kept.count(False)} rows dropped"
    else:
        wrong = [i for i, (s, k) in enumerate(zip(scores, kept)) if s != t and k != (s > t)]
        assert not wrong, f"[{name}] kept: {len(wrong)} rows disagree with score > threshold {t!r} (first row {wrong[0]})"
    d = r["density"]
    exp = mr.paper_threshold(np.asarray(d["x"]), np.asarray(d["y"]), scores)
    assert (t is None) == (exp is None), f"[{name}] threshold: expected {exp!r}, got {t!r}"
    if t is not None:
        check_scalar(name, "threshold (paper's rule)", t, exp, 1e-9)


# ---------------------------------------------------------------- degenerate inputs

@needs_rust
@pytest.mark.parametrize("name", list(FALLBACKS))
def test_fallback(cases, name):
    c = cases(name)
    r = c.rust()
    scores = r.get("scores")
    n = len(c.table["label"])
    assert isinstance(scores, list) and len(scores) == n, f"[{name}] scores: expected {n} values, got {str(scores)[:200]}"
    bad = [i for i, s in enumerate(scores) if s is None or not math.isfinite(float(s))]
    assert not bad, f"[{name}] scores: {len(bad)} not finite (first row {bad[0]}: {scores[bad[0]]!r})"
    lab = np.nonzero(c.labelled)[0]
    off = [i for i in lab if not close(scores[i], c.table["label"][i], 1e-12)]
    assert not off, (
        f"[{name}] scores of labelled rows: expected the label (fallback), row {off[0]}: "
        f"label {c.table['label'][off[0]]!r}, score {scores[off[0]]!r} ({len(off)} rows differ)"
    )
    # Without a fitted model nothing is pruned (unlabelled rows hold a placeholder score).
    kept = r.get("kept")
    assert kept is not None and all(kept), f"[{name}] kept: a fallback must keep every landmark"
    assert r.get("threshold") is None, f"[{name}] threshold: a fallback has none, got {r.get('threshold')!r}"
