#!/usr/bin/env python3
"""rostest node: predictor_node swaps its model mid-race (dynamic_reconfigure model_dir).

Once the EV predicts with the shipped KM-DKL model, a copy with nudged weights (another model id)
is requested: the messages must carry the new id soon after, every prediction period on either
side of the swap must have its message (sim-time stamps no more than 1.5 periods apart), and the
first message of the new model must be the model's own (no CAV stand-in: the history is kept).
Then a model with NaN weights is requested: it fails its self-check, the diagnostics WARN with
the reason, and the swapped-in model keeps predicting. The swap's latency against its 2 s target
is measured in bench/model_swap.py (not here: a loaded test machine says little about time)."""
import shutil
import sys
import tempfile
import time
import unittest
from pathlib import Path

import dynamic_reconfigure.client
import rospy
import rostest
import torch

from kmdkl_racing.msg import TrajectoryPrediction
from kmdkl_racing.paths import config_path
from kmdkl_racing.prediction.cards import model_id
from kmdkl_racing.prediction.storage import WEIGHTS_FILE, read_metadata, save_model

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from rostest_helpers import Collector, Diagnostics, values, wait_until  # noqa: E402

SHIPPED = config_path("models", "kmdkl")
PERIOD = 0.1            # s of simulated time between predictions (config/nodes.yaml predictor_node.rate 10 Hz)
STARTUP_S = 240.0       # wall-clock s until the EV predicts with the shipped model
SWAP_S = 30.0           # wall-clock s the swap may take on a loaded test machine (target: 2 s, bench/model_swap.py)


def model_copy(directory: Path, change) -> Path:
    """The shipped KM-DKL model with its weights changed by `change(state)`, saved as a new model."""
    metadata = read_metadata(SHIPPED)
    state = torch.load(SHIPPED / WEIGHTS_FILE, weights_only=True)
    change(state)
    save_model(directory, state, {k: v for k, v in metadata.items() if k not in ("format", "weights_sha256", "id")})
    return directory


def nudged(state):
    key = next(key for key in state if key.endswith("raw_noise"))
    state[key] = state[key] + 1e-3


def poisoned(state):
    key = next(key for key in state if key.startswith("encoder") and key.endswith("weight"))
    state[key] = torch.full_like(state[key], float("nan"))


class ModelSwapMidRace(unittest.TestCase):
    def setUp(self):
        self.directory = Path(tempfile.mkdtemp(prefix="model_swap_"))

    def tearDown(self):
        shutil.rmtree(self.directory, ignore_errors=True)

    def test_the_model_is_swapped_mid_race_without_a_missed_period(self):
        predictions = Collector("/ego/opponent/prediction", TrajectoryPrediction)
        diagnostics = Diagnostics()
        shipped_id = model_id(read_metadata(SHIPPED))
        new_dir = model_copy(self.directory / "nudged", nudged)
        bad_dir = model_copy(self.directory / "nan", poisoned)
        new_id = model_id(read_metadata(new_dir))
        self.assertNotEqual(new_id, shipped_id)

        def own(identifier, since=0.0):
            return [m for _, m in predictions.since(since) if m.model_id == identifier and m.predictor == "kmdkl"]

        self.assertTrue(wait_until(lambda: len(own(shipped_id)) >= 30, STARTUP_S),
                        "the EV never predicted with the shipped model %s: %s"
                        % (shipped_id, sorted({(m.predictor, m.model_id) for _, m in predictions.since(0.0)})))
        client = dynamic_reconfigure.client.Client("/ego/predictor", timeout=30)
        requested = rospy.get_time()
        requested_wall = time.monotonic()
        client.update_configuration({"model_dir": str(new_dir)})
        self.assertTrue(wait_until(lambda: own(new_id), SWAP_S), "no prediction of the new model %s" % new_id)
        rospy.loginfo("model_swap_check: the first prediction of %s arrived %.2f s (wall) after the request",
                      new_id, time.monotonic() - requested_wall)
        self.assertTrue(wait_until(lambda: len(own(new_id)) >= 20, SWAP_S))
        messages = [m for _, m in predictions.since(requested - 5.0)]
        ids = [m.model_id for m in messages]
        first_new = ids.index(new_id)
        # the old model until the swap, the new one from then on; its first message is its own
        self.assertEqual(set(ids[:first_new]) - {""}, {shipped_id})
        self.assertEqual(set(ids[first_new:]) - {""}, {new_id})
        self.assertEqual(messages[first_new].predictor, "kmdkl")
        # no prediction period missed across the swap: consecutive stamps at most 1.5 periods apart
        stamps = [m.header.stamp.to_sec() for m in messages[max(0, first_new - 20):first_new + 20]]
        gaps = [b - a for a, b in zip(stamps, stamps[1:])]
        self.assertLessEqual(max(gaps), 1.5 * PERIOD, "a prediction period was missed at the swap: gaps %s"
                             % ["%.2f" % g for g in gaps])
        self.assertTrue(wait_until(lambda: any(values(status).get("model id") == new_id
                                               for _, status in diagnostics.matching("prediction")), 10.0),
                        "the diagnostics never named the new model")

        # a broken model: refused after its self-check, WARN with the reason, the new model stays
        broken_at = rospy.get_time()
        client.update_configuration({"model_dir": str(bad_dir)})

        def warned():
            return [s for t, s in diagnostics.matching("prediction") if t >= broken_at
                    and s.level == s.WARN and "model swap to %s failed" % bad_dir in s.message]

        self.assertTrue(wait_until(warned, SWAP_S), "no WARN for the broken model: %s"
                        % sorted({s.message for t, s in diagnostics.matching("prediction") if t >= broken_at}))
        self.assertIn("self-check", warned()[-1].message)
        self.assertIn("keeping %s" % new_id, warned()[-1].message)
        later = rospy.get_time()
        self.assertTrue(wait_until(lambda: len(own(new_id, later)) >= 10, SWAP_S))
        self.assertEqual({m.model_id for _, m in predictions.since(later)} - {""}, {new_id})


if __name__ == "__main__":
    rospy.init_node("model_swap_check")
    rostest.rosrun("kmdkl_racing", "model_swap_check", ModelSwapMidRace)
