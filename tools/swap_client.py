#!/usr/bin/env python3
"""Ask a running predictor_node for another model mid-race and measure the swap (tools/model_lifecycle.py's
last step; needs a ROS master with the race running, `source env.sh`).

    python tools/swap_client.py --model-dir /abs/models/kmdkl_coop --out swap.json [--after 8] [--node /ego/predictor]

Waits until the EV has predicted for `--after` s of simulated time with one model (the one it
started with), then sets the node's dynamic_reconfigure `model_dir` and keeps every prediction
message (receive time in wall and simulated clocks, header stamp, model id, predictor field) for
`--keep` s of simulated time after the new model's first message. Writes the request's times,
the first message of the new model, the latency (wall and simulated time) and the largest gap
between consecutive prediction stamps around the swap (a missed period shows as a gap above 1.5
periods) to --out, and prints them.
"""
import argparse
import json
import sys
import threading
import time
from pathlib import Path

import dynamic_reconfigure.client
import rospy

from kmdkl_racing.msg import TrajectoryPrediction
from kmdkl_racing.prediction.cards import model_id
from kmdkl_racing.prediction.storage import read_metadata

PERIOD_S = 0.1  # predictor_node's 10 Hz (config/nodes.yaml)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model-dir", required=True, help="the model directory to swap to (absolute)")
    parser.add_argument("--out", required=True, help="JSON of the measurements")
    parser.add_argument("--node", default="/ego/predictor", help="the predictor node (default /ego/predictor)")
    parser.add_argument("--topic", default="/ego/opponent/prediction")
    parser.add_argument("--after", type=float, default=8.0, help="s of simulated predictions before the request")
    parser.add_argument("--keep", type=float, default=5.0, help="s of simulated time kept after the swap")
    parser.add_argument("--timeout", type=float, default=600.0, help="wall-clock s before giving up")
    args = parser.parse_args()
    new_id = model_id(read_metadata(args.model_dir))
    rospy.init_node("swap_client", anonymous=True, disable_signals=True)
    lock = threading.Lock()
    messages = []

    def on_prediction(message):
        with lock:
            messages.append({"wall": time.monotonic(), "sim": rospy.get_time(), "stamp": message.header.stamp.to_sec(),
                             "model_id": message.model_id, "predictor": message.predictor})

    rospy.Subscriber(args.topic, TrajectoryPrediction, on_prediction, queue_size=100)
    deadline = time.monotonic() + args.timeout

    def wait(condition):
        while time.monotonic() < deadline and not rospy.is_shutdown():
            with lock:
                if condition(list(messages)):
                    return True
            time.sleep(0.02)
        return False

    def started(seen):
        own = [m for m in seen if m["model_id"] and m["predictor"] == "kmdkl"]
        return bool(own) and own[-1]["sim"] - own[0]["sim"] >= args.after

    if not wait(started):
        print("swap_client: the EV never predicted with a model for %.0f s" % args.after, file=sys.stderr)
        return 1
    with lock:
        old_id = [m for m in messages if m["model_id"]][-1]["model_id"]
    client = dynamic_reconfigure.client.Client(args.node, timeout=30)
    request = {"wall": time.monotonic(), "sim": rospy.get_time()}
    client.update_configuration({"model_dir": str(Path(args.model_dir).resolve())})
    if not wait(lambda seen: any(m["model_id"] == new_id for m in seen)):
        print("swap_client: no prediction of %s after the request" % new_id, file=sys.stderr)
        return 1
    with lock:
        first = next(m for m in messages if m["model_id"] == new_id)
    wait(lambda seen: seen[-1]["sim"] >= first["sim"] + args.keep)
    with lock:
        seen = list(messages)
    around = [m for m in seen if request["sim"] - 3.0 <= m["sim"] <= first["sim"] + args.keep]
    stamps = [m["stamp"] for m in around]
    gaps = [b - a for a, b in zip(stamps, stamps[1:])]
    after = [m for m in seen if m["sim"] >= first["sim"]]
    figures = {
        "old_model_id": old_id, "new_model_id": new_id, "model_dir": str(Path(args.model_dir).resolve()),
        "request_sim_s": request["sim"], "first_new_prediction_sim_s": first["sim"],
        "latency_wall_s": first["wall"] - request["wall"], "latency_sim_s": first["sim"] - request["sim"],
        "first_new_prediction_predictor": first["predictor"],
        "messages_around_swap": len(around), "max_stamp_gap_s": max(gaps) if gaps else None,
        "missed_periods": sum(1 for gap in gaps if gap > 1.5 * PERIOD_S),
        "old_id_after_swap": sum(1 for m in after if m["model_id"] == old_id),
        "stand_ins_around_swap": sum(1 for m in around if "->" in m["predictor"]),
        "messages": [{k: m[k] for k in ("sim", "stamp", "model_id", "predictor")} for m in around],
    }
    Path(args.out).write_text(json.dumps(figures, indent=1) + "\n")
    print("swap %s -> %s: first prediction of the new model %.2f s (wall) / %.2f s (simulated) after the request; "
          "largest gap between prediction stamps around it %.0f ms (%d missed periods), %d CAV stand-ins"
          % (old_id, new_id, figures["latency_wall_s"], figures["latency_sim_s"],
             1e3 * (figures["max_stamp_gap_s"] or 0.0), figures["missed_periods"], figures["stand_ins_around_swap"]))
    rospy.signal_shutdown("done")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
