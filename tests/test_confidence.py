"""Calibrated confidence: known-answer fits, monotonicity, the model file, reliability bins."""

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose

from conftest import load_script
from normalgrasp import confidence
from normalgrasp.errors import ConfigError, InputError

TRUE_COEFFICIENTS = np.array([3.0, 2.0, -1.0, 1.5])  # score, robustness, guessed_contacts, width_margin
TRUE_INTERCEPT = -2.5


def synthetic(rng, n, coefficients=TRUE_COEFFICIENTS, intercept=TRUE_INTERCEPT):
    """Feature rows of :data:`confidence.FEATURES` and outcomes drawn from a known logistic model."""
    X = np.column_stack([rng.uniform(0, 1, n), rng.uniform(0, 1, n), rng.random(n) < 0.3, rng.uniform(0, 1, n)])
    p = 1 / (1 + np.exp(-(intercept + X @ coefficients)))
    return X, rng.random(n) < p


def grid_predictions(model):
    """Predictions ``(s, r)`` on a grid of scores (rows) and robustness (columns), other features fixed."""
    s, r = np.meshgrid(np.linspace(0, 1, 21), np.linspace(0, 1, 21), indexing="ij")
    k = s.size
    p = confidence.predict(s.ravel(), r.ravel(), np.zeros(k, bool), np.full(k, 0.05), np.full(k, 0.06), 0.10, model)
    return p.reshape(s.shape)


def test_width_margin_is_the_room_left_in_the_gripper():
    X = confidence.features([0.8, 0.5], [1.0, 0.25], [False, True], [0.025, 0.10], [0.035, 0.10], 0.10)
    assert_allclose(X, [[0.8, 1.0, 0.0, 0.75], [0.5, 0.25, 1.0, 0.0]])


def test_features_reject_unknown_robustness():
    with pytest.raises(InputError, match="robustness"):
        confidence.features([0.8], [np.nan], [False], [0.05], [0.06], 0.10)


def test_fit_recovers_a_known_logistic_model():
    rng = np.random.default_rng(0)
    X, y = synthetic(rng, 20000)
    model = confidence.fit(X, y, fitted_on="synthetic")
    assert_allclose(model["coefficients"], TRUE_COEFFICIENTS, atol=0.2)
    assert model["intercept"] == pytest.approx(TRUE_INTERCEPT, abs=0.2)
    assert model["grasps"] == 20000 and model["successes"] == int(y.sum()) and model["fitted_on"] == "synthetic"
    assert json.loads(json.dumps(model)) == model


def test_fit_is_deterministic():
    X, y = synthetic(np.random.default_rng(1), 500)
    assert confidence.fit(X, y) == confidence.fit(X.copy(), y.copy())


def test_a_negative_score_effect_is_clipped_to_zero_and_the_rest_refitted():
    rng = np.random.default_rng(2)
    X, y = synthetic(rng, 20000, coefficients=np.array([-2.0, 2.0, -1.0, 1.5]), intercept=-1.0)
    model = confidence.fit(X, y)
    score, robustness, guessed, margin = model["coefficients"]
    assert score == 0.0
    assert robustness == pytest.approx(2.0, abs=0.25) and guessed == pytest.approx(-1.0, abs=0.25)
    assert margin == pytest.approx(1.5, abs=0.25)


@pytest.mark.parametrize("truth", [TRUE_COEFFICIENTS, np.array([-2.0, -1.0, 0.5, 0.5])])
def test_predict_is_monotone_in_score_and_robustness(truth):
    X, y = synthetic(np.random.default_rng(3), 5000, coefficients=truth)
    p = grid_predictions(confidence.fit(X, y))
    assert np.all((p >= 0) & (p <= 1))
    assert np.all(np.diff(p, axis=0) >= 0) and np.all(np.diff(p, axis=1) >= 0)


@pytest.mark.parametrize("text, match", [
    ("{not json", "not readable JSON"),
    (json.dumps({"schema": "other/1"}), "schema"),
    (json.dumps({"schema": confidence.SCHEMA, "features": ["score"], "coefficients": [1.0], "intercept": 0.0}), "features"),
    (json.dumps({"schema": confidence.SCHEMA, "features": list(confidence.FEATURES), "coefficients": [1.0, "a", 0, 0],
                 "intercept": 0.0}), "coefficients"),
    (json.dumps({"schema": confidence.SCHEMA, "features": list(confidence.FEATURES), "coefficients": [-1.0, 1.0, 0, 0],
                 "intercept": 0.0}), ">= 0"),
])
def test_a_malformed_model_file_is_a_config_error(tmp_path, text, match):
    path = tmp_path / "confidence.json"
    path.write_text(text)
    with pytest.raises(ConfigError, match=match):
        confidence.load_model(path)


def test_a_missing_model_file_is_a_config_error_unless_allowed(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        confidence.load_model(tmp_path / "none.json")
    assert confidence.load_model(tmp_path / "none.json", missing_ok=True) is None


def test_reliability_of_a_calibrated_set_follows_the_diagonal():
    rng = np.random.default_rng(4)
    p = rng.uniform(0, 1, 5000)
    rows = confidence.reliability(p, rng.random(5000) < p, bins=10)
    assert [r["bin_lo"] for r in rows] == pytest.approx(np.arange(10) / 10)
    assert sum(r["count"] for r in rows) == 5000
    full = [r for r in rows if r["count"] >= 200]
    assert len(full) == 10
    for r in full:
        assert r["bin_lo"] <= r["mean_predicted"] <= r["bin_hi"]
        assert abs(r["observed"] - r["mean_predicted"]) < 0.1


def test_reliability_puts_one_in_the_last_bin_and_leaves_empty_bins_empty():
    rows = confidence.reliability([1.0, 0.95, 0.05], [True, False, False], bins=10)
    assert rows[9]["count"] == 2 and rows[9]["observed"] == 0.5 and rows[0]["count"] == 1
    assert rows[5] == {"bin_lo": 0.5, "bin_hi": 0.6, "count": 0, "mean_predicted": None, "observed": None}


def test_shipped_model_loads():
    model = confidence.load_model(missing_ok=True)
    if model is None:
        pytest.skip("no shipped model at normalgrasp/data/confidence.json")
    assert model["grasps"] == sum(run["grasps"] for run in model["fitted_on"]) >= model["successes"]
    # a green, robust grasp is likelier than the benchmark's average grasp to succeed, a weak one less likely
    base_rate = model["successes"] / model["grasps"]
    p = confidence.predict([0.9, 0.3], [1.0, 0.2], [False, True], [0.04, 0.09], [0.05, 0.10], 0.10)
    assert p[0] > base_rate > p[1]
    assert np.all(np.diff(grid_predictions(None), axis=0) >= 0)


def test_report_has_a_calibration_section_only_with_confidences():
    from normalgrasp.sim.benchmark import calibration_markdown

    trials = [{"attempts": [{"confidence": 0.85, "success": True}, {"confidence": 0.15, "success": False}]}]
    lines = calibration_markdown(trials)
    assert "## Confidence calibration" in lines and "| 0.8-0.9 | 1 | 0.85 | 1.00 |" in lines
    assert calibration_markdown([{"attempts": [{"confidence": None, "success": True}]}]) == []


def test_fit_script_writes_a_model_and_evaluates_it(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    script = load_script("fit_confidence")
    rng = np.random.default_rng(5)
    X, y = synthetic(rng, 400)
    attempts = [{"score": s, "robustness": r, "guessed_contacts": bool(g), "width": 0.1 * (1 - m), "opening": 0.1,
                 "max_opening": 0.1, "success": bool(ok)} for (s, r, g, m), ok in zip(X, y)]
    meta = {"planner": "normalgrasp", "mode": "partial", "seed": 0, "trials": 1, "attempts": 1}
    run = tmp_path / "run" / "partial"
    run.mkdir(parents=True)
    (run / "results.json").write_text(json.dumps({"schema": "normalgrasp.sim/1", "meta": meta,
                                                  "trials": [{"attempts": attempts}, {"attempts": [{"success": True}]}]}))
    model_path, png = tmp_path / "model.json", tmp_path / "reliability.png"
    assert script.main([str(tmp_path / "run"), "-o", str(model_path), "--png", str(png)]) == 0
    model = confidence.load_model(model_path)
    assert model["grasps"] == 400 and model["fitted_on"][0]["grasps"] == 400
    assert_allclose(model["coefficients"], confidence.fit(X, y)["coefficients"], atol=1e-3)
    assert png.stat().st_size > 5000
    out = capsys.readouterr().out
    assert "| bin | count | mean predicted | observed |" in out and "1 attempt(s) without the calibration fields" in out
    assert script.main([str(tmp_path / "run"), "--evaluate-only", str(model_path)]) == 0
    assert script.main([str(tmp_path / "nowhere"), "-o", str(model_path)]) == InputError.exit_code


def test_isotonic_recalibration_is_monotone_with_blocks_of_twenty_and_fixes_a_too_smooth_logistic():
    rng = np.random.default_rng(5)
    n = 4000
    score = rng.uniform(0, 1, n)
    # success is a step: grasps scoring over 0.7 succeed 95 times in 100, the rest 10 in 100
    success = rng.uniform(0, 1, n) < np.where(score > 0.7, 0.95, 0.10)
    X = confidence.features(score, np.ones(n), np.zeros(n, bool), np.full(n, 0.05), np.full(n, 0.07), 0.1)
    model = confidence.fit(X, success)
    knots_z, knots_p = np.asarray(model["isotonic"]["z"]), np.asarray(model["isotonic"]["p"])
    assert np.all(np.diff(knots_z) >= 0) and np.all(np.diff(knots_p) >= 0)
    z_block, p_block = confidence.isotonic(np.arange(55.0), np.r_[np.zeros(30), np.ones(25)])
    assert p_block.tolist() == [pytest.approx(1 / 32)] * 2 + [pytest.approx(26 / 27)] * 2  # (s + 1) / (n + 2)
    assert z_block.tolist() == [0, 29, 30, 54]  # each step's first and last predictor
    # flat across a step, a ramp only between steps: a grasp inside a step gets that step's rate
    assert np.interp([5.0, 25.0, 31.0, 50.0], z_block, p_block) == pytest.approx([1 / 32, 1 / 32, 26 / 27, 26 / 27])
    z_block, p_block = confidence.isotonic(np.arange(45.0), np.r_[np.zeros(30), np.ones(15)])
    assert p_block.tolist() == [pytest.approx(16 / 47)] * 2  # 15 successes are too few for a step of their own
    grid = np.linspace(0, 1, 101)
    p = confidence.predict(grid, np.ones(101), np.zeros(101, bool), np.full(101, 0.05), np.full(101, 0.07), 0.1, model)
    assert np.all(np.diff(p) >= 0)
    assert abs(p[90] - 0.95) < 0.05 and abs(p[40] - 0.10) < 0.05  # the step, not a logistic blur across it
    for row in confidence.reliability(confidence.predict(score, np.ones(n), np.zeros(n, bool), np.full(n, 0.05),
                                                          np.full(n, 0.07), 0.1, model), success):
        if row["count"] >= 200:
            assert abs(row["observed"] - row["mean_predicted"]) < 0.1
