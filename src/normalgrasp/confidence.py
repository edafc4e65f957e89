"""Calibrated confidence per grasp: the simulated benchmark's observed success rate for grasps like it.

A logistic regression on four features of a grasp (:data:`FEATURES`), fitted on the attempts
recorded by ``normalgrasp sim`` (``benchmarks/fit_confidence.py``) and shipped as
``normalgrasp/data/confidence.json``, then recalibrated by isotonic regression (pool adjacent
violators, blocks of at least :data:`MIN_BLOCK` grasps) of the observed successes on its linear
predictor ``z = intercept + features @ coefficients``::

    confidence = interp(z, isotonic z, isotonic p)

The logistic form alone was too smooth for what the benchmark shows: grasps it put at 0.4-0.6
succeeded one time in ten, those it put at 0.85 nine in ten. The model is monotone
non-decreasing in score and in robustness: their coefficients are constrained to be >= 0 in the
fit, and the isotonic map never falls. NumPy only.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .errors import ConfigError, InputError

SCHEMA = "normalgrasp.confidence/1"
FEATURES = ("score", "robustness", "guessed_contacts", "width_margin")
MONOTONE = ("score", "robustness")  # coefficients constrained to >= 0
L2 = 1.0  # penalty on the squared coefficients (not the intercept), in units of the log-likelihood
NEWTON_TOL = 1e-10  # the fit stops when no parameter changes by more than this
NEWTON_ITERATIONS = 100
MIN_BLOCK = 20  # grasps per step of the isotonic map at least: no step rests on a handful of trials


def features(scores, robustness, guessed, widths, openings, max_opening) -> np.ndarray:
    """The ``(k, F)`` float feature rows of ``k`` grasps, columns :data:`FEATURES`.

    scores : (k,) float in [0, 1], the detector's score.
    robustness : (k,) float in [0, 1], fraction of perturbed poses that still close collision-free.
    guessed : (k,) bool, a pad's contacts include points added by completion.
    widths : (k,) float, distance between the two contacts, m.
    openings : (k,) float, opening commanded before closing, m (checked, not a feature).
    max_opening : float or (k,) float, the gripper's maximum opening, m.

    ``width_margin`` is ``(max_opening - widths) / max_opening``: the room the gripper has left.
    """
    max_opening = np.asarray(max_opening, float)
    if not np.all(max_opening > 0):
        raise InputError(f"`max_opening` must be > 0 m, got {np.min(max_opening)}")
    columns = [np.asarray(a, float).ravel() for a in (scores, robustness, guessed, widths, openings)]
    k = len(columns[0])
    for name, c in zip(("scores", "robustness", "guessed", "widths", "openings"), columns):
        if len(c) != k:
            raise InputError(f"`{name}` must have {k} rows like `scores`, got {len(c)}")
        if not np.all(np.isfinite(c)):
            raise InputError(f"`{name}` must be finite, got {np.count_nonzero(~np.isfinite(c))} non-finite value(s)")
    scores, robustness, guessed, widths, _ = columns
    return np.column_stack([scores, robustness, guessed, (max_opening - widths) / max_opening])


def fit(features: np.ndarray, successes, fitted_on=None, l2: float = L2) -> dict:
    """A logistic regression of ``successes`` on ``features``, by Newton's method with an L2
    penalty ``l2`` on the coefficients; deterministic.

    features : (n, F) float, columns :data:`FEATURES` (see :func:`features`).
    successes : (n,) bool, the grasp succeeded.
    fitted_on : JSON-ready note of the results the rows come from.

    Monotonicity in score and robustness is enforced by an active set: while a coefficient of
    :data:`MONOTONE` is negative, the most negative one is fixed at 0 and the others are refitted.
    Returns the JSON-ready model that :func:`predict` takes.
    """
    X = np.asarray(features, float)
    y = np.asarray(successes, float).ravel()
    if X.ndim != 2 or X.shape[1] != len(FEATURES):
        raise InputError(f"`features` must have shape (n, {len(FEATURES)}), got {X.shape}")
    if len(y) != len(X) or len(X) == 0:
        raise InputError(f"`successes` must have {len(X)} rows like `features` (at least 1), got {len(y)}")
    if l2 < 0:
        raise InputError(f"`l2` must be >= 0, got {l2}")
    free = np.ones(len(FEATURES), bool)
    while True:
        intercept, w = _newton(X[:, free], y, l2)
        coefficients = np.zeros(len(FEATURES))
        coefficients[free] = w
        negative = [i for i, name in enumerate(FEATURES) if name in MONOTONE and coefficients[i] < 0]
        if not negative:
            break
        free[min(negative, key=lambda i: coefficients[i])] = False
    knots_z, knots_p = isotonic(intercept + X @ coefficients, y)
    return {
        "schema": SCHEMA, "features": list(FEATURES), "coefficients": [float(c) for c in coefficients],
        "intercept": float(intercept), "monotone": list(MONOTONE), "l2": float(l2),
        "isotonic": {"z": [float(v) for v in knots_z], "p": [float(v) for v in knots_p]},
        "grasps": int(len(y)), "successes": int(y.sum()), "fitted_on": fitted_on,
    }


def isotonic(z: np.ndarray, y: np.ndarray, min_block: int = MIN_BLOCK) -> tuple:
    """Knots ``(z (2b,), p (2b,))`` of the non-decreasing step fit of ``y`` on ``z`` (pool adjacent
    violators), each step holding at least ``min_block`` rows (smaller ones merged into a
    neighbour); ``p`` is each step's success rate with a uniform prior (never exactly 0 or 1),
    given at the step's lowest and highest predictor ``z``."""
    order = np.argsort(z, kind="stable")
    blocks = [[float(y[i]), float(z[i]), 1] for i in order]  # [sum y, sum z, count]
    merged: list = []
    for b in blocks:
        merged.append(b)
        while len(merged) > 1 and (merged[-2][0] / merged[-2][2] >= merged[-1][0] / merged[-1][2]
                                   or merged[-2][2] < min_block):
            top = merged.pop()
            merged[-1] = [merged[-1][k] + top[k] for k in range(3)]
    while len(merged) > 1 and merged[-1][2] < min_block:  # the last block too
        top = merged.pop()
        merged[-1] = [merged[-1][k] + top[k] for k in range(3)]
    # each step's rate with a uniform prior ((s + 1) / (n + 2)): 0 of 20 is not a certainty
    rates = np.maximum.accumulate([(b[0] + 1.0) / (b[2] + 2.0) for b in merged])
    # two knots per step, at its first and last predictor: flat across the step, a ramp only in
    # the gap to the next (as scikit-learn's IsotonicRegression); knots at the steps' means
    # ramped through a wide step and put its grasps up to 20 points under what they did
    sorted_z = z[order]
    ends = np.cumsum([b[2] for b in merged])
    starts = ends - np.array([b[2] for b in merged])
    knots_z = np.column_stack([sorted_z[starts], sorted_z[ends - 1]]).ravel()
    return np.asarray(knots_z, float), np.repeat(rates, 2)


def _newton(X: np.ndarray, y: np.ndarray, l2: float) -> tuple:
    """``(intercept, coefficients (F,))`` minimising the logistic loss plus ``l2 / 2 |coefficients|^2``,
    with step halving so the loss never rises."""
    A = np.column_stack([np.ones(len(X)), X])
    penalty = np.full(A.shape[1], l2)
    penalty[0] = 0.0
    beta = np.zeros(A.shape[1])
    beta[0] = np.log((y.sum() + 0.5) / (len(y) - y.sum() + 0.5))
    loss = _loss(A, y, beta, penalty)
    for _ in range(NEWTON_ITERATIONS):
        p = _sigmoid(A @ beta)
        gradient = A.T @ (p - y) + penalty * beta
        hessian = (A * (p * (1 - p))[:, None]).T @ A + np.diag(penalty) + 1e-12 * np.eye(len(beta))
        step = np.linalg.solve(hessian, gradient)
        for _ in range(50):
            trial = beta - step
            trial_loss = _loss(A, y, trial, penalty)
            if trial_loss <= loss:
                break
            step *= 0.5
        beta, loss = trial, trial_loss
        if np.max(np.abs(step)) < NEWTON_TOL:
            break
    return beta[0], beta[1:]


def _loss(A: np.ndarray, y: np.ndarray, beta: np.ndarray, penalty: np.ndarray) -> float:
    z = A @ beta
    return float(np.sum(np.logaddexp(0.0, z) - y * z) + 0.5 * np.sum(penalty * beta**2))


def _sigmoid(z: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * z))


def predict(scores, robustness, guessed, widths, openings, max_opening, model: "dict | None" = None) -> np.ndarray:
    """The ``(k,)`` probability that each grasp succeeds (arguments as for :func:`features`).

    model : a dict from :func:`fit` or :func:`load_model`; None loads the shipped model
    (ConfigError if it is missing or malformed). Non-decreasing in score and robustness.
    """
    model = load_model() if model is None else _checked(model, "the given model")
    X = features(scores, robustness, guessed, widths, openings, max_opening)
    z = model["intercept"] + X @ np.asarray(model["coefficients"], float)
    if "isotonic" in model:
        return np.interp(z, model["isotonic"]["z"], model["isotonic"]["p"])
    return _sigmoid(z)


def shipped_path():
    """The shipped model ``normalgrasp/data/confidence.json`` (a Traversable)."""
    from importlib.resources import files

    return files("normalgrasp") / "data" / "confidence.json"


def load_model(path=None, missing_ok: bool = False) -> "dict | None":
    """The model in the JSON file ``path`` (default: the shipped one), checked.

    Raises ConfigError if the file is missing (or returns None with ``missing_ok``) or malformed.
    """
    source = shipped_path() if path is None else Path(path)
    if not source.is_file():
        if missing_ok:
            return None
        raise ConfigError(f"confidence model '{source}' not found; fit one with benchmarks/fit_confidence.py")
    try:
        model = json.loads(source.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"confidence model '{source}' is not readable JSON: {exc}") from None
    return _checked(model, f"confidence model '{source}'")


def _checked(model, source: str) -> dict:
    """``model`` if it is a model of :data:`SCHEMA` with finite parameters that keep monotonicity."""
    def bad(why):
        return ConfigError(f"{source} is malformed: {why}")

    if not isinstance(model, dict) or model.get("schema") != SCHEMA:
        raise bad(f"schema must be '{SCHEMA}'")
    if model.get("features") != list(FEATURES):
        raise bad(f"features must be {list(FEATURES)}, got {model.get('features')}")
    try:
        coefficients = np.asarray(model["coefficients"], float)
        intercept = float(model["intercept"])
    except (KeyError, TypeError, ValueError) as exc:
        raise bad(f"coefficients and intercept must be numbers ({type(exc).__name__}: {exc})") from None
    if coefficients.shape != (len(FEATURES),) or not np.all(np.isfinite(coefficients)) or not np.isfinite(intercept):
        raise bad(f"need {len(FEATURES)} finite coefficients and a finite intercept")
    if any(coefficients[FEATURES.index(name)] < 0 for name in MONOTONE):
        raise bad(f"the coefficients of {', '.join(MONOTONE)} must be >= 0")
    if "isotonic" in model:
        try:
            kz, kp = (np.asarray(model["isotonic"][k], float) for k in ("z", "p"))
        except (KeyError, TypeError, ValueError) as exc:
            raise bad(f"isotonic must hold lists z and p ({type(exc).__name__}: {exc})") from None
        if kz.ndim != 1 or kz.shape != kp.shape or len(kz) == 0 or not (np.all(np.isfinite(kz)) and np.all(np.isfinite(kp))):
            raise bad("isotonic z and p must be equal-length lists of finite numbers")
        if np.any(np.diff(kz) < 0) or np.any(np.diff(kp) < 0) or kp.min() < 0 or kp.max() > 1:
            raise bad("isotonic z and p must be non-decreasing, p within [0, 1]")
    return model


def reliability(predicted, successes, bins: int = 10) -> list:
    """The reliability diagram's rows: ``bins`` equal bins of ``predicted`` over [0, 1] (the last
    one closed), each ``dict(bin_lo, bin_hi, count, mean_predicted, observed)``; the means are
    None in an empty bin.

    predicted : (n,) float in [0, 1]; successes : (n,) bool.
    """
    p = np.asarray(predicted, float).ravel()
    y = np.asarray(successes, float).ravel()
    if bins < 1:
        raise InputError(f"`bins` must be >= 1, got {bins}")
    if len(y) != len(p):
        raise InputError(f"`successes` must have {len(p)} rows like `predicted`, got {len(y)}")
    if np.any(~np.isfinite(p) | (p < 0) | (p > 1)):
        raise InputError("`predicted` must be in [0, 1]")
    index = np.minimum((p * bins).astype(int), bins - 1)
    rows = []
    for b in range(bins):
        mask = index == b
        n = int(mask.sum())
        rows.append({"bin_lo": b / bins, "bin_hi": (b + 1) / bins, "count": n,
                     "mean_predicted": float(p[mask].mean()) if n else None,
                     "observed": float(y[mask].mean()) if n else None})
    return rows


def reliability_markdown(rows: list) -> list:
    """Lines of a markdown table of the non-empty :func:`reliability` rows: bin, count, mean
    predicted, observed."""
    lines = ["| bin | count | mean predicted | observed |", "|---|---|---|---|"]
    lines += [f"| {r['bin_lo']:.1f}-{r['bin_hi']:.1f} | {r['count']} | {r['mean_predicted']:.2f} | {r['observed']:.2f} |"
              for r in rows if r["count"]]
    return lines


__all__ = ["FEATURES", "features", "fit", "predict", "load_model", "reliability", "reliability_markdown"]
