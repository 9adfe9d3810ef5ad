#!/usr/bin/env python3
"""Benchmark: `map_scorer model fit` (Rust) against scikit-learn's ElasticNetCV.

    .cache/venv/tools/bin/python scripts/bench_model.py [--bin target/release/map_scorer]
        [--sizes 10000,100000] [--repeats 5,3] [--match-tol 1e-13]

Data: tests/python/model_data.py, N rows x the 7 predictors, every row labelled, fold ids
0..9 (a seeded permutation mod 10). Both sides run the same job: 7 alphas (.1 .5 .7 .9 .95
.99 1) x 100 lambdas (ratio 1e-4) x 10 folds on the same z-scored predictors and folds, then
a refit on all rows.

- rust: wall time of the whole `map_scorer model fit --csv ... --fold-ids ... --json ...`
  process (CSV parsing, the CV above plus its ridge (alpha 0) CV path for the report, final
  fit, KDE of the N scores on >= 512 points, JSON writing). `rust --lambda` is a single fit
  through the same process: the fixed cost (parse, KDE, JSON) that is not CV.
- sklearn: ElasticNetCV(l1_ratio=[7 alphas], alphas=100, eps=1e-4, cv=PredefinedSplit(folds),
  n_jobs=1, precompute='auto').fit(Z, y) on the z-scored predictors (timed: the fit only), at
  tol=1e-4 (sklearn's default) and at --match-tol (Rust's TOLERANCE; note the criteria differ:
  Rust stops on the largest coordinate change relative to the largest coefficient, sklearn on
  the same kind of test followed by a duality-gap test).
Each time is the median of the repeats; ratio = sklearn / rust (> 1: Rust faster). As a check,
sklearn's chosen (l1_ratio, alpha) at --match-tol is compared with Rust's (alpha, lambda_min):
ElasticNetCV has no 1-SE rule, so it is Rust's lambda_min that should agree.

BLAS threads and kernel are printed as threadpoolctl reports them; the environment is not
changed (see the machine notes on OPENBLAS_CORETYPE).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "tests" / "python"))

import model_data as md  # noqa: E402

K = 10


def time_cmd(cmd, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        p = subprocess.run(cmd, capture_output=True, text=True)
        times.append(time.perf_counter() - t0)
        if p.returncode != 0:
            sys.exit(f"failed ({p.returncode}): {' '.join(cmd)}\n{p.stderr}")
    return statistics.median(times), times


def time_sklearn(Z, y, folds, tol, repeats):
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.linear_model import ElasticNetCV
    from sklearn.model_selection import PredefinedSplit

    times, model, warned = [], None, 0
    for _ in range(repeats):
        m = ElasticNetCV(
            l1_ratio=md.DEFAULT_ALPHAS,
            alphas=100,
            eps=1e-4,
            cv=PredefinedSplit(folds),
            tol=tol,
            n_jobs=1,
            max_iter=100_000,
        )
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always", ConvergenceWarning)
            t0 = time.perf_counter()
            m.fit(Z, y)
            times.append(time.perf_counter() - t0)
        warned += sum(issubclass(x.category, ConvergenceWarning) for x in w)
        model = m
    return statistics.median(times), times, model, warned


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bin", default=os.environ.get("MAP_SCORER_BIN", str(REPO / "target/release/map_scorer")))
    ap.add_argument("--sizes", default="10000,100000")
    ap.add_argument("--repeats", default="5,3", help="per size (last value repeats)")
    ap.add_argument("--match-tol", type=float, default=1e-13)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    reps = [int(r) for r in args.repeats.split(",")]
    reps += [reps[-1]] * (len(sizes) - len(reps))
    if not Path(args.bin).exists():
        sys.exit(f"no binary at {args.bin} (build with cargo build --release, or pass --bin)")

    import sklearn.linear_model  # noqa: F401  (loads its BLAS/OpenMP before threadpoolctl looks)
    from threadpoolctl import threadpool_info

    print(f"rust binary: {args.bin}; load average {os.getloadavg()[0]:.2f} (1 min) before the run")
    print(f"OPENBLAS_CORETYPE={os.environ.get('OPENBLAS_CORETYPE', '(unset)')} "
          f"OPENBLAS_L2_SIZE={os.environ.get('OPENBLAS_L2_SIZE', '(unset)')} cores={os.cpu_count()}")
    for info in threadpool_info():
        print(f"threadpoolctl: {info.get('internal_api')} {info.get('version')} threads={info.get('num_threads')} "
              f"arch={info.get('architecture', '-')} ({Path(info.get('filepath', '')).name})")
    import sklearn

    print(f"numpy {np.__version__}, scikit-learn {sklearn.__version__}")
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_model_") as tmp:
        tmp = Path(tmp)
        for n, r in zip(sizes, reps):
            t = md.make_table(n, args.seed)
            csv, fids, out = tmp / f"t{n}.csv", tmp / f"f{n}.txt", tmp / f"o{n}.json"
            md.write_csv(csv, t)
            folds = md.fold_ids(n, K, args.seed)
            md.write_fold_ids(fids, folds)
            X = np.column_stack([t[p] for p in md.PREDICTORS])
            y = t["label"]
            Z = (X - X.mean(0)) / X.std(0, ddof=0)
            base = [args.bin, "model", "fit", "--csv", str(csv), "--predictors", ",".join(md.PREDICTORS)]
            rust, rust_all = time_cmd(base + ["--folds", str(K), "--fold-ids", str(fids), "--json", str(out)], r)
            rj = json.loads(out.read_text())
            single, _ = time_cmd(base + ["--lambda", "0.001", "--alpha", "0.5", "--json", str(tmp / "s.json")], r)
            sk4, sk4_all, _, w4 = time_sklearn(Z, y, folds, 1e-4, r)
            skm, skm_all, m, wm = time_sklearn(Z, y, folds, args.match_tol, r)
            agree = (abs(m.l1_ratio_ - rj["alpha"]) < 1e-12
                     and abs(m.alpha_ - rj["lambda_min"]) <= 1e-9 * rj["lambda_min"])
            rows.append((n, r, rust, single, sk4, w4, skm, wm, agree, m.l1_ratio_, m.alpha_, rj["alpha"], rj["lambda_min"]))
            print(f"n={n}: rust {['%.3f' % x for x in rust_all]}  sklearn tol=1e-4 {['%.3f' % x for x in sk4_all]}  "
                  f"sklearn tol={args.match_tol:g} {['%.3f' % x for x in skm_all]}", flush=True)

    tm = f"{args.match_tol:g}"
    print()
    print(f"| rows | repeats | rust model fit (s) | rust --lambda single fit (s) | sklearn tol=1e-4 (s) | "
          f"ratio | sklearn tol={tm} (s) | ratio | same alpha & lambda_min |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    for n, r, rust, single, sk4, w4, skm, wm, agree, *_ in rows:
        note4 = f" ({w4} ConvergenceWarnings)" if w4 else ""
        notem = f" ({wm} ConvergenceWarnings)" if wm else ""
        print(f"| {n} | {r} | {rust:.3f} | {single:.3f} | {sk4:.3f}{note4} | {sk4 / rust:.2f} | "
              f"{skm:.3f}{notem} | {skm / rust:.2f} | {'yes' if agree else 'NO'} |")
    for n, *_, sl1, sa, ra, rl in rows:
        print(f"n={n}: sklearn (tol {tm}) l1_ratio_={sl1} alpha_={sa!r}; rust alpha={ra} lambda_min={rl!r}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
