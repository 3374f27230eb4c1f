"""Open-loop replay: a predictor replayed on a recorded race makes the race's own predictions,
recalibration included (it is fed the OV's states as the EV had them, as in the race)."""
import numpy as np

from kmdkl_racing.apps.open_loop import prediction_ticks, replay
from kmdkl_racing.apps.race import Racer
from kmdkl_racing.session.config import RaceConfig
from kmdkl_racing.prediction.calibrated import CalibratedPredictor
from kmdkl_racing.prediction.registry import create_predictor


class Recording(CalibratedPredictor):
    """The recalibrated predictor `calibrated`, keeping every distribution it returned and every observed stamp."""

    def __init__(self, calibrated):
        super().__init__(calibrated.inner, calibrated.recalibrator)
        self.predictions, self.observed = [], []

    def observe(self, stamp, xy):
        self.observed.append(stamp)
        return super().observe(stamp, xy)

    def predict(self, history):
        distribution = super().predict(history)
        self.predictions.append(distribution)
        return distribution


def test_a_replayed_recalibrated_predictor_reproduces_the_races_own_predictions(track):
    config = RaceConfig.from_yaml(None, policy="passive", predictor="cav", laps=1, max_duration=4.0, seed=7,
                                  predictor_options={"calibration": "online"})
    log = Racer().run(config).log
    predictor = Recording(create_predictor("cav", track, {"calibration": "online"}))
    predictor.reset(config.seed)
    stride = config.controls_per_prediction
    rows = prediction_ticks(log, stride, 1, predictor.horizon * predictor.dt)
    scores = replay(track, log, predictor, rows, stride, plan_dt=1.0 / config.control_rate)
    assert len(scores) == len(rows) > 10
    # the race predicted at every stride-th tick from the start: the replayed rows are those of its predictions
    made = {round(float(t), 6): i for i, t in enumerate(log["pred_t"])}
    matched = [made[round(float(log["t"][row]), 6)] for row in rows]
    replayed = np.array([p.xy_cov for p in predictor.predictions])
    np.testing.assert_allclose(replayed, log["pred_xy_cov"][matched], rtol=1e-9, atol=1e-12)
    scales = np.array([p.covariance_scale for p in predictor.predictions])
    # CAV's circle grew at the long steps, as in the race (its 2-sigma level's scale: 1.7-1.8 here,
    # while the short steps' shrank)
    assert np.all(scales[-1, -3:] > 1.5) and np.all(scales[-1, :3] < 1.0)
    # fed once per new OV state, in order, never one from after the prediction it preceded
    assert np.all(np.diff(predictor.observed) > 0)
    assert predictor.observed[-1] <= float(log["t"][rows[-1]]) + 1e-9


def test_a_horizon_ending_a_rounding_error_past_the_log_is_still_scored(track):
    """prediction_ticks admits a horizon up to 1e-9 s past the log's last row (times are sums of
    floats); its truth look-up is clipped there, as in the closed-loop scoring, so its step-N
    scores are finite, not NaN."""
    config = RaceConfig.from_yaml(None, policy="passive", predictor="cav", laps=1, max_duration=3.0, seed=7)
    log = Racer().run(config).log
    predictor = create_predictor("cav", track, {})
    stride, horizon_s = config.controls_per_prediction, predictor.horizon * predictor.dt
    last = int(np.searchsorted(log["t"], log["t"][20] + horizon_s - 1e-6))  # the row the horizon of row 20 ends at
    cut = {name: values[:last + 1] for name, values in log.items() if len(values) == len(log["t"])}
    cut["t"] = cut["t"].copy()
    cut["t"][-1] = cut["t"][20] + horizon_s - 1e-12  # the last row a rounding error short of the horizon's end
    rows = prediction_ticks(cut, stride, 1, horizon_s)
    assert rows[-1] == 20
    scores = replay(track, cut, predictor, rows, stride, plan_dt=1.0 / config.control_rate)
    assert np.isfinite(scores.lon_error[-1]).all() and np.isfinite(scores.nll[-1]).all()
