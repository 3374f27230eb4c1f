"""The shipped models (config/models/) predict what they predicted when these numbers were taken:
each learned kind built by name with config/predictor.yaml's options (recalibrated as configured,
from its model.json's offline calibration), one prediction on a fixed window, the OV's positions
observed a little off that prediction, and a second prediction after them (the recalibration
moved). A change in how models are built, loaded, sampled or recalibrated shows here.

The numbers were computed on the development machine (torch CPU, one thread) before the
model build was restructured; the tolerance leaves room for another BLAS's rounding only.
"""
import numpy as np
import pytest
import torch

from kmdkl_racing.prediction.base import InteractionHistory
from kmdkl_racing.prediction.registry import create_predictor
from kmdkl_racing.prediction.rollout import constant_speed_plan

HISTORY = 10
OFFSET = np.array([0.05, -0.03])  # m, where the OV is observed relative to the first prediction's mean


def fixed_history(track, stamp: float) -> InteractionHistory:
    """The OV 1.1 m ahead of the EV, both entering the second segment, weaving a little."""
    steps = np.arange(HISTORY) - (HISTORY - 1)
    s_ov = track.segments[1].s_start - 0.4 + 0.1 * 1.6 * steps
    ov = np.column_stack([track.wrap(s_ov), 0.12 + 0.04 * np.sin(0.7 * steps), 0.05 * np.cos(0.5 * steps),
                          1.6 + 0.02 * steps])
    ev = np.column_stack([track.wrap(s_ov - 1.1), -0.1 + 0.03 * np.cos(0.4 * steps), np.zeros(HISTORY),
                          1.75 + 0.01 * steps])
    x, y, psi = track.to_cartesian(ov[-1:, 0], ov[-1:, 1], ov[-1:, 2])
    ov_state = np.array([x[0], y[0], psi[0], ov[-1, 3], 0.0, 0.0])
    return InteractionHistory(stamp, ev, ov, ov_state, ev_plan=constant_speed_plan(track, ev[-1], 12, 0.1))


def fixed_predictions(kind: str, track, options=None) -> dict:
    """The figures the test compares (see the module docstring), the predictor's options changed by
    `options`."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        predictor = create_predictor(kind, track, options=options)
        predictor.reset(0)
        first = predictor.predict(fixed_history(track, 0.0))
        for step in range(predictor.horizon):
            predictor.observe(0.1 * (step + 1), first.xy_mean[step] + OFFSET)
        second = predictor.predict(fixed_history(track, 1.3))
    finally:
        torch.set_num_threads(threads)
    steps = [0, 5, 11]
    return {"xy_mean": first.xy_mean[steps], "xy_cov": first.xy_cov[steps].reshape(len(steps), 4),
            "frenet_mean_last": first.frenet_mean[-1],
            "samples": [float(np.sum(first.samples)), float(np.sum(first.samples ** 2))],
            "second_xy_mean_last": second.xy_mean[-1], "second_xy_cov_last": second.xy_cov[-1].reshape(4)}


EXPECTED = {
    'kmdkl': {
        'xy_mean': [
            [2.059192814178469, 0.12984998280641005],
            [2.818527361728097, 0.3380246011108197],
            [3.321629699859018, 1.0851196485721553],
        ],
        'xy_cov': [
            [0.0005293370943838576, -2.373716990640896e-05, -2.373716990640896e-05, 8.775483372199516e-05],
            [0.0036979241029513354, 0.002559518562324597, 0.002559518562324597, 0.007101861868089036],
            [0.008900514345486504, -0.01050143136420063, -0.01050143136420063, 0.031108875849914598],
        ],
        'frenet_mean_last': [3.9601566826954593, -0.037712996782254746, -0.07022856722810342, 1.5796129869538804],
        'samples': [1404.316212227143, 3615.880909701592],
        'second_xy_mean_last': [3.2972209346409174, 1.135633005947185],
        'second_xy_cov_last': [0.004969454843015633, -0.0054286191093620775,
            -0.0054286191093620775, 0.015564147469794001],
    },
    'dkl': {
        'xy_mean': [
            [2.0511660097877225, 0.1287101402422149],
            [2.7815750487711193, 0.31792777173176634],
            [3.2642187594860093, 1.039727036979996],
        ],
        'xy_cov': [
            [0.0005589072316695985, -2.2828466975759384e-05, -2.2828466975759384e-05, 7.687042225347188e-05],
            [0.0035820724471766962, 0.002309237775663243, 0.002309237775663243, 0.005855229775748534],
            [0.011545256085183784, -0.011390908952968166, -0.011390908952968166, 0.029652031851114303],
        ],
        'frenet_mean_last': [3.9203415667061035, 0.023045846519430264, -0.00399802383534615, 1.5684020485681065],
        'samples': [1411.5329234371507, 3542.074756334424],
        'second_xy_mean_last': [3.2341328634355127, 1.092512971517664],
        'second_xy_cov_last': [0.005941794793055757, -0.005705061788425736,
            -0.005705061788425736, 0.015300895119342043],
    },
    'gpr': {
        'xy_mean': [
            [2.060333749034063, 0.12793935119449595],
            [2.8593946269623896, 0.2576604800913512],
            [3.478163894759472, 0.8518478584942819],
        ],
        'xy_cov': [
            [0.0006383470182899895, -2.9872921879356837e-05, -2.9872921879356837e-05, 0.00011525083276624754],
            [0.005307046766489236, 0.004583695192880007, 0.004583695192880007, 0.008545461606349966],
            [0.007718435304369921, -0.006909563239624678, -0.006909563239624678, 0.05898661302427461],
        ],
        'frenet_mean_last': [3.75240452712952, -0.20473198211365598, -0.2884068185682036, 1.4417677057464917],
        'samples': [1302.456719549577, 3485.878903488042],
        'second_xy_mean_last': [3.460625483980833, 0.9247846522117159],
        'second_xy_cov_last': [0.005721537612569243, -0.007323524525379865,
            -0.007323524525379865, 0.0337228482380483],
    },
    'dnn': {
        'xy_mean': [
            [2.0606577457941757, 0.12328243710419563],
            [2.826126917828954, 0.20928276515553823],
            [3.4827557979172767, 0.7573947814796174],
        ],
        'xy_cov': [
            [0.001088246706402543, 0.000152346048384013, 0.000152346048384013, 0.00022692635506895489],
            [0.0379894525366685, -0.023576161073555722, -0.023576161073555722, 0.058647483381269565],
            [0.10437869145774185, 0.09558253020546138, 0.09558253020546138, 0.5207325993008379],
        ],
        'frenet_mean_last': [3.6705430067317777, -0.30780389312077083, -0.2624838513029751, 1.3903249423560324],
        'samples': [1249.8566757716537, 3375.9328497603237],
        'second_xy_mean_last': [3.4483380614636387, 0.7557244762954131],
        'second_xy_cov_last': [0.09729596786712359, 0.053166755547684214, 0.053166755547684214, 0.21589530632246842],
    },
}


@pytest.mark.parametrize("kind", ["kmdkl", "dkl", "gpr", "dnn"])
def test_the_shipped_models_predict_as_before(track, kind):
    # in one calibration group, as when the numbers were taken (KM-DKL ships with the band's own since)
    found = fixed_predictions(kind, track, {"calibration_band": None})
    for key, expected in EXPECTED[kind].items():
        np.testing.assert_allclose(np.asarray(found[key], dtype=float), np.asarray(expected, dtype=float),
                                   rtol=1e-7, atol=1e-10, err_msg="%s: %s" % (kind, key))


def test_in_the_band_kmdkl_starts_from_its_band_calibration(track):
    """The fixed window has the OV 1.1 m ahead: in the passing band. With the shipped options the
    first prediction is the one-group one with each step's covariance times the band's offline
    scale over the validation one (nothing matured yet); means and samples are unchanged."""
    shipped, one_group = fixed_predictions("kmdkl", track), fixed_predictions("kmdkl", track, {"calibration_band": None})
    offline = create_predictor("kmdkl", track).recalibrator.offline
    ratio = (offline.band.scales / offline.scales)[[0, 5, 11]]
    assert ratio[-1] > 1.0  # the band widens the long steps (step 1: 0.88, its one-step errors are not larger)
    np.testing.assert_allclose(shipped["xy_cov"], np.asarray(one_group["xy_cov"]) * ratio[:, None], rtol=1e-9)
    for key in ("xy_mean", "frenet_mean_last", "samples"):
        np.testing.assert_array_equal(shipped[key], one_group[key])
