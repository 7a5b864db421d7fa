"""Benchmark: UCI Auto-MPG, supervised, on MATLAB's ``tunefis`` split (odd rows train, even
rows validate), the tuned Mamdani next to the usual regressors, all in ONE run.

Data: datasets/auto-mpg/auto-mpg.data.toml (the six inputs of MATLAB's example; rows with a
missing value dropped: 392 cars, 196 train / 196 validate). Rows of the table, each with the
validation RMSE (mpg), the train RMSE and the time it took to fit (or tune) and predict:

* ``rulebases/auto-mpg.toml`` untuned, and tuned by ``fuzzytune.evaluation.generic.tune_on``
  (least-squares output terms, then differential evolution on every MF parameter);
* linear regression (numpy ``lstsq`` with an intercept);
* scikit-learn's ``GradientBoostingRegressor`` (its defaults, ``random_state=0``);
* pyFUME: Takagi-Sugeno models from fuzzy c-means clusters with Gaussian antecedents,
  first-order (least-squares) and zero-order consequents, when it imports; a model that
  fails is one line saying why (pyFUME 0.3.1's ``suglms`` fails on Python 3.11:
  ``np.c_[Unpack[slices]]`` is not an unpacking there: printed as it fails, then run again
  with ``Unpack`` replaced by a tuple, which is what that line means; its generated model
  source also needs ``np`` under numpy 2, which the benchmark provides).

Issue 22's target: the tuned Mamdani's validation RMSE <= linear regression's (printed).

Usage::

    PYTHONPATH=$PWD .venv/bin/python benchmarks/bench_auto_mpg.py [--budget default]
        [--workers 1] [--clusters 3] [--out /tmp/auto-mpg-tuned.toml]
"""

from __future__ import annotations

import argparse
import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from fuzzytune.evaluation.generic import DataObjective, data_scores, tune_on
from fuzzytune.formats.toml import load_rulebase, save_rulebase
from fuzzytune.tabular.table import load_log

ROOT = Path(__file__).resolve().parents[1]
RULEBASE = ROOT / "rulebases" / "auto-mpg.toml"
DATA = ROOT / "datasets" / "auto-mpg" / "auto-mpg.data.toml"


def _rmse(pred: np.ndarray, y: np.ndarray) -> float:
    return data_scores(np.asarray(pred, dtype=float).reshape(y.shape), y)["rmse"]


_TYPING_UNPACK: dict[str, Any] = {}


def linear(xtr: np.ndarray, ytr: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """Least squares with an intercept (numpy only)."""
    coef, *_ = np.linalg.lstsq(np.c_[xtr, np.ones(len(xtr))], ytr, rcond=None)
    return lambda x: np.c_[x, np.ones(len(x))] @ coef


def gradient_boosting(xtr: np.ndarray, ytr: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    from sklearn.ensemble import GradientBoostingRegressor

    model = GradientBoostingRegressor(random_state=0).fit(xtr, ytr[:, 0])
    return lambda x: model.predict(x)[:, None]


class _Unpack:
    """``Unpack[slices]`` as the tuple ``np.c_[...]`` expects (pyFUME 0.3.1's intent)."""

    def __getitem__(self, items: Any) -> tuple[Any, ...]:
        return tuple(items)


def pyfume_ts(
    xtr: np.ndarray,
    ytr: np.ndarray,
    names: list[str],
    clusters: int,
    order: str = "first",
    shim: bool = False,
) -> Callable[[np.ndarray], np.ndarray]:
    """pyFUME's pipeline on the given split (its own loader would re-split the data), with
    first-order (``suglms``) or zero-order consequents; ``shim`` mends pyFUME 0.3.1's
    ``np.c_[Unpack[slices]]`` (module docstring)."""
    import pyfume
    import pyfume.simpfulfier

    # pyFUME 0.3.1 writes its model as Python source and exec()s it in simpfulfier's globals;
    # under numpy 2 that source holds reprs like ``np.float64(1.5)``, and simpfulfier does not
    # import numpy: give it the name (the source is pyFUME's own, generated from our numbers)
    pyfume.simpfulfier.np = np  # type: ignore[attr-defined]
    import pyfume.EstimateConsequentParameters as ecp

    ecp.Unpack = _Unpack() if shim else _TYPING_UNPACK.setdefault("u", ecp.Unpack)
    np.random.seed(0)  # noqa: NPY002 (pyFUME's fuzzy c-means draws from the global generator)
    cl = pyfume.Clusterer(x_train=xtr, y_train=ytr[:, 0], nr_clus=clusters, verbose=False)
    _, partition, _ = cl.cluster(method="fcm")
    ae = pyfume.AntecedentEstimator(x_train=xtr, partition_matrix=partition)
    antecedents = ae.determineMF(mf_shape="gauss", merge_threshold=1.0)
    fsc = pyfume.FireStrengthCalculator(
        antecedent_parameters=antecedents,
        nr_clus=clusters,
        variable_names=names,
        categorical_indices=None,
    )
    firing = fsc.calculate_fire_strength(data=xtr)
    ce = pyfume.ConsequentEstimator(x_train=xtr, y_train=ytr[:, 0], firing_strengths=firing)
    consequents = ce.suglms() if order == "first" else ce.zero_order()
    model = pyfume.SugenoFISBuilder(
        antecedents,
        consequents,
        names,
        extreme_values=ae._extreme_values,
        model_order=order,
        save_simpful_code=False,
        verbose=False,
    ).get_model()

    def predict(x: np.ndarray) -> np.ndarray:
        tester = pyfume.SugenoFISTester(model=model, test_data=x, variable_names=names)
        return np.asarray(tester.predict()[0], dtype=float).reshape(-1, 1)

    return predict


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", default="default", choices=("small", "default", "large"))
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--clusters", type=int, default=3, help="pyFUME's number of clusters")
    ap.add_argument("--out", type=Path, default=Path("/tmp/auto-mpg-tuned.toml"))
    args = ap.parse_args(argv)
    # every candidate gets its own engine, and each warns once about the few cars no rule
    # covers (the output's default is returned for them and counted): quiet for the table
    logging.getLogger("fuzzytune.engines.fast").setLevel(logging.ERROR)

    rb = load_rulebase(RULEBASE)
    data = load_log(DATA, inputs=rb.input_names)
    train, test = data.part("train"), data.part("test")
    names = list(data.inputs)
    print(
        f"Auto-MPG: {data.n} rows ({train.n} train = odd rows, {test.n} validate = even rows), "
        f"inputs {', '.join(names)}; target {', '.join(data.targets)}"
    )
    rows: list[dict[str, Any]] = []

    def add(name: str, fit: Callable[[], Callable[[np.ndarray], np.ndarray]]) -> None:
        t0 = time.perf_counter()
        try:
            predict = fit()
            tr, te = _rmse(predict(train.X), train.Y), _rmse(predict(test.X), test.Y)
        except Exception as err:  # a peer that fails is reported, not fatal
            msg = str(err).splitlines()[0] if str(err) else ""
            print(f"{name}: failed: {type(err).__name__}: {msg}")
            return
        rows.append({"model": name, "train": tr, "validate": te, "s": time.perf_counter() - t0})

    t0 = time.perf_counter()
    untuned_tr = DataObjective(train)(rb)
    untuned_te = DataObjective(test)(rb)
    rows.append(
        {
            "model": "Mamdani untuned (auto-mpg.toml)",
            "train": untuned_tr,
            "validate": untuned_te,
            "s": time.perf_counter() - t0,
        }
    )
    t0 = time.perf_counter()
    result = tune_on(
        rb, data=data, budget=args.budget, workers=args.workers, progress=False, baselines=False
    )
    tuned = result.rulebase
    rows.append(
        {
            "model": f"Mamdani tuned (tune_on, budget {args.budget})",
            "train": DataObjective(train)(tuned),
            "validate": DataObjective(test)(tuned),
            "s": time.perf_counter() - t0,
        }
    )
    save_rulebase(tuned, args.out)
    add("linear regression (numpy lstsq)", lambda: linear(train.X, train.Y))
    add("GradientBoostingRegressor (sklearn)", lambda: gradient_boosting(train.X, train.Y))
    try:
        import pyfume  # noqa: F401
    except Exception as err:  # not installed, or broken beside the pinned set
        print(
            f"pyFUME: not run: {type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}"
        )
    else:
        for order, shim in (("first", False), ("first", True), ("zero", False)):
            add(
                f"pyFUME {order}-order TS ({args.clusters} clusters)"
                + (", Unpack shim" if shim else ""),
                lambda o=order, s=shim: pyfume_ts(train.X, train.Y, names, args.clusters, o, s),
            )

    print()
    print(f"{'model':46s} {'train RMSE':>10s} {'valid. RMSE':>11s} {'time s':>8s}")
    for r in rows:
        print(f"{r['model']:46s} {r['train']:10.3f} {r['validate']:11.3f} {r['s']:8.2f}")
    lin = next((r for r in rows if r["model"].startswith("linear")), None)
    best = rows[1]
    print()
    res = result.result
    print(
        f"tuned rule file: {args.out} ({len(res.names)} parameters, {res.nit} generations, "
        f"{res.nfev} evaluations)"
    )
    if lin is not None:
        ok = best["validate"] <= lin["validate"]
        print(
            f"target (issue 22): tuned Mamdani validation RMSE {best['validate']:.3f} <= linear "
            f"regression {lin['validate']:.3f}: {'MET' if ok else 'NOT MET'}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
