"""predictor_node's predictions of every other car, ROS-free (session.opponent_predictions, issue 28):
states routed by car id to each car's own history and recalibration, the prediction radius (with
several cars only), the cars in range predicted in one batched call, a stale or lost car degrading
its own prediction only, and a switch, a hot swap and a clock jump applied to every car."""
import numpy as np
import pytest

from kmdkl_racing.prediction.online import load_guarded
from kmdkl_racing.prediction.rollout import SampledRolloutPredictor
from kmdkl_racing.ros.params import node_settings
from kmdkl_racing.session.opponent_predictions import OpponentPredictions
from kmdkl_racing.vehicle_state import CarState

SETTINGS = node_settings("predictor_node", lambda name, default: default)
SPEED, DT = 1.5, 0.1


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def kmdkl(track):
    guard = load_guarded("kmdkl", track)
    assert guard.load_error is None, guard.load_error
    return guard


def state(track, car, stamp, s, e_lat=0.0):
    x, y, psi = (float(v) for v in track.to_cartesian(track.wrap(s), e_lat, 0.0))
    return CarState(car, stamp, np.array([x, y, psi, SPEED, 0.0, 0.0]), float(track.wrap(s)), e_lat, 0.0)


def predictions_of(track, guard, cars):
    return OpponentPredictions(track, cars, guard, SETTINGS.state_timeout, SETTINGS.lost_after,
                               SETTINGS.prediction_radius)


def drive(track, predictions, gaps, periods, start=0, silent=()):
    """`periods` prediction periods from period `start` on, the EV at SPEED, each car of `gaps` that far
    ahead of it (m along the track), its state sent each period unless it is `silent`; the last period."""
    period = None
    for k in range(start, start + periods):
        t = DT * k
        predictions.on_own_state(state(track, "ego", t, SPEED * t))
        for car, gap in gaps.items():
            if car not in silent:
                predictions.on_opponent_state(state(track, car, t, SPEED * t + gap, 0.2))
        period = predictions.period(t)
    return period


def test_states_go_to_the_car_they_name_and_strangers_are_dropped_and_counted(track):
    predictions = predictions_of(track, load_guarded("cav", track), ("opp", "opp2"))
    assert predictions.on_opponent_state(state(track, "opp2", 0.0, 3.0)) == "opp2"
    assert predictions.on_opponent_state(state(track, "", 0.0, 2.0)) == "opp"  # no car id: the first car's
    assert predictions.on_opponent_state(state(track, "ghost", 0.0, 4.0)) is None
    assert predictions.on_opponent_state(state(track, "ghost", 0.1, 4.0)) is None
    assert predictions.strangers == {"ghost": 2}
    assert predictions.cars["opp"].state.s == pytest.approx(2.0)
    assert predictions.cars["opp2"].state.s == pytest.approx(3.0)
    assert [len(car.observations) for car in predictions.cars.values()] == [1, 1]


def test_with_one_other_car_every_state_is_its(track):
    predictions = predictions_of(track, load_guarded("cav", track), ("opp",))
    assert predictions.on_opponent_state(state(track, "opp2", 0.0, 3.0)) == "opp"
    assert predictions.strangers == {}


def test_each_car_has_its_own_history_and_the_radius_applies_with_several_cars_only(track, kmdkl):
    radius = SETTINGS.prediction_radius
    far = radius + 2.0
    assert far < track.length / 2  # beyond the radius both ways round
    several = predictions_of(track, kmdkl.twin(), ("opp", "opp2"))
    period = drive(track, several, {"opp": 1.2, "opp2": far}, 5)
    assert [item.car for item in period.predictions] == ["opp"]
    opp, opp2 = several.cars["opp"], several.cars["opp2"]
    assert opp.in_range and not opp2.in_range
    assert opp2.reason.startswith("out of the %.1f m prediction radius" % radius) and opp2.published == 0
    # the car out of range keeps its own history, ready when it comes near
    assert len(opp2.buffer) == len(opp.buffer) == 5
    assert opp2.buffer.history().ov_frenet[-1, 0] == pytest.approx(track.wrap(SPEED * 0.4 + far))
    assert opp.buffer.history().ov_frenet[-1, 0] == pytest.approx(track.wrap(SPEED * 0.4 + 1.2))
    period = drive(track, several, {"opp": 1.2, "opp2": radius - 1.0}, 1, start=5)
    assert [item.car for item in period.predictions] == ["opp", "opp2"] and opp2.in_range
    # one other car: predicted wherever it is
    one = predictions_of(track, load_guarded("cav", track), ("opp",))
    period = drive(track, one, {"opp": far}, 3)
    assert [item.car for item in period.predictions] == ["opp"] and one.cars["opp"].reason == "ok"


def test_the_cars_in_range_are_predicted_in_one_batch_each_with_its_own_predictor(track, kmdkl, monkeypatch):
    batches = []
    original = SampledRolloutPredictor.predict_many

    def counted(self, predictors, histories):
        batches.append(len(predictors))
        return original(self, predictors, histories)

    monkeypatch.setattr(SampledRolloutPredictor, "predict_many", counted)
    predictions = predictions_of(track, kmdkl.twin(), ("opp", "opp2", "opp3"))
    guards = [car.guard for car in predictions.cars.values()]
    assert len({id(guard.predictor) for guard in guards}) == 3
    assert len({id(guard.predictor.inner.model) for guard in guards}) == 1  # the model loaded once
    gaps = {"opp": 1.2, "opp2": -1.5, "opp3": SETTINGS.prediction_radius + 2.0}
    length = kmdkl.predictor.history_length
    drive(track, predictions, gaps, length - 1)
    assert batches == []  # CAV stands in while the histories are short
    period = drive(track, predictions, gaps, 1, start=length - 1)
    assert batches == [2]
    assert [(item.car, item.prediction.predictor, item.fallback_reason) for item in period.predictions] == [
        ("opp", "kmdkl", None), ("opp2", "kmdkl", None)]
    assert period.seconds > 0.0
    ahead, behind = (item.prediction.frenet_mean[0, 0] for item in period.predictions)
    assert track.gap(ahead, behind) == pytest.approx(2.7, abs=0.5)
    drive(track, predictions, gaps, 2, start=length)
    assert batches == [2, 2, 2]
    # each car's recalibrator scored its own car's states against its own predictions
    matured = [car.guard.calibration_status()["matured"][0] for car in predictions.cars.values()]
    assert matured[0] > 0 and matured[1] > 0 and matured[2] == 0


def test_a_stale_car_falls_back_alone_and_a_lost_one_stops_alone(track, kmdkl):
    predictions = predictions_of(track, kmdkl.twin(), ("opp", "opp2"))
    gaps = {"opp": 1.2, "opp2": -1.5}
    length = kmdkl.predictor.history_length
    drive(track, predictions, gaps, length + 1)
    silent = 6  # periods: opp2's state 0.6 s old, older than state_timeout, younger than lost_after
    assert SETTINGS.state_timeout < silent * DT < SETTINGS.lost_after
    period = drive(track, predictions, gaps, silent, start=length + 1, silent=("opp2",))
    by_car = {item.car: item for item in period.predictions}
    assert by_car["opp"].prediction.predictor == "kmdkl" and by_car["opp"].fallback_reason is None
    assert by_car["opp2"].prediction.predictor == "kmdkl->cav"
    assert by_car["opp2"].fallback_reason == "opponent state 0.60 s old"
    period = drive(track, predictions, gaps, silent, start=length + 1 + silent, silent=("opp2",))  # 1.2 s old
    assert [(item.car, item.prediction.predictor) for item in period.predictions] == [("opp", "kmdkl")]
    opp, opp2 = predictions.cars["opp"], predictions.cars["opp2"]
    assert opp2.reason == "opponent state lost (1.2 s old): not predicting" and len(opp2.buffer) == 0
    assert opp.reason == "ok" and opp.fallbacks == length - 1 < opp2.fallbacks


def test_the_age_rule_names_the_oldest_input_and_is_the_headless_races_too():
    """`input_age`, the one rule of predictor_node and the headless race: lost beyond lost_after (no
    prediction), stale beyond state_timeout (CAV stands in), naming the older of the two states."""
    from kmdkl_racing.session.config import input_age

    assert input_age(1.0, 0.95, 0.9, 0.25, 1.0) == (None, None)
    assert input_age(1.0, 0.95, 0.6, 0.25, 1.0) == (None, "opponent state 0.40 s old")
    assert input_age(1.0, 0.5, 0.9, 0.25, 1.0) == (None, "own state 0.50 s old")
    assert input_age(2.0, 0.5, 1.9, 0.25, 1.0) == ("own state lost (1.5 s old): not predicting", None)


def test_a_switch_a_swap_and_a_clock_jump_apply_to_every_car(track, kmdkl):
    predictions = predictions_of(track, kmdkl.twin(), ("opp", "opp2"))
    drive(track, predictions, {"opp": 1.2, "opp2": -1.5}, 3)
    predictions.install(kmdkl.twin())  # a hot swap: the histories kept
    guards = [car.guard for car in predictions.cars.values()]
    assert guards[0].predictor is not guards[1].predictor
    assert [len(car.buffer) for car in predictions.cars.values()] == [3, 3]
    predictions.install(load_guarded("cav", track))  # one that needs a shorter history: resized to it
    assert [(car.guard.name, car.buffer.length, len(car.buffer)) for car in predictions.cars.values()] == [
        ("cav", 1, 1), ("cav", 1, 1)]
    predictions.use(kmdkl.twin())  # a switch: fresh histories
    assert [(car.guard.name, len(car.buffer)) for car in predictions.cars.values()] == [("kmdkl", 0), ("kmdkl", 0)]
    drive(track, predictions, {"opp": 1.2, "opp2": -1.5}, 2, start=3)
    predictions.restart()  # the clock jumped
    assert predictions.own is None
    assert all(car.state is None and len(car.buffer) == 0 for car in predictions.cars.values())
    assert predictions.period(0.0).predictions == []
    assert [car.reason for car in predictions.cars.values()] == ["waiting for the opponent's state"] * 2
