#!/usr/bin/env python3
"""Observer of the dead-master race (dead_master.launch, driven by test/rostest/test_dead_master_ros.py).

Everything it needs from the master it asks for while the master is alive: its subscriptions, and each
node's XML-RPC URI. Then, every WRITE_EVERY s of wall time, it writes what it sees to ~out (JSON,
replaced atomically): the race (both cars' progress and speed, major collisions, the MPCCs' command
rates), the `network` and `mpcc` diagnostics of the EV, and whether each node still answers on its own
URI (getPid, no master involved), so that the test can kill the master and read on.
"""
import json
import os
import sys
import threading
import time
import xmlrpc.client

import rosgraph
import rospy

from kmdkl_racing.msg import TrajectoryPrediction, VehicleCommand

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from fault_tools import DiagnosticsLog, RaceWatch  # noqa: E402
from rostest_helpers import Collector  # noqa: E402

NODES = ["/sim", "/ego/estimator", "/ego/state_exchange", "/ego/predictor", "/ego/mpcc", "/ego/lap_timer",
         "/opp/estimator", "/opp/state_exchange", "/opp/mpcc", "/opp/lap_timer", "/track_publisher", "/rosout"]
STATUSES = ("ego/mpcc: network", "ego/mpcc: mpcc", "ego/predictor: network", "opp/mpcc: network")
WRITE_EVERY = 0.5


class Transport(xmlrpc.client.Transport):
    def make_connection(self, host):
        connection = super().make_connection(host)
        connection.timeout = 1.0
        return connection


def answers(uri):
    """The pid the node at `uri` gives, None when it does not answer."""
    try:
        code, _, pid = xmlrpc.client.ServerProxy(uri, transport=Transport()).getPid("/dead_master_check")
        return int(pid) if code == 1 else None
    except Exception:  # noqa: BLE001
        return None


def main():
    rospy.init_node("dead_master_check")
    out = rospy.get_param("~out")
    diagnostics = DiagnosticsLog()
    race = RaceWatch(18.025)
    plans = {car: Collector("/%s/plan" % car, TrajectoryPrediction) for car in ("ego", "opp")}
    commands = {car: Collector("/%s/command" % car, VehicleCommand) for car in ("ego", "opp")}
    predictions = Collector("/ego/opponent/prediction", TrajectoryPrediction)
    uris, lock = {}, threading.Lock()

    def look_up():  # while the master answers: the nodes' URIs (a respawned node gets a new one: look again)
        master = rosgraph.Master("/dead_master_check")
        while not rospy.is_shutdown():
            for node in NODES:
                try:
                    uri = master.lookupNode(node)
                except Exception:  # noqa: BLE001 (not there yet, or the master is dead)
                    continue
                with lock:
                    uris[node] = uri
            time.sleep(1.0)

    threading.Thread(target=look_up, daemon=True).start()
    while not rospy.is_shutdown():
        now = rospy.get_time()
        with lock:
            known = dict(uris)
        state = {
            "wall": time.time(), "sim_time": now,
            "racing": all(p.items for p in plans.values()),
            "progress": {car: race.at(car) for car in ("ego", "opp")},
            "speed": {car: race.speed(car) for car in ("ego", "opp")},
            "majors": len(race.majors()), "non_finite": race.non_finite,
            "command_hz": {car: len(c.since(now - 2.0)) / 2.0 for car, c in commands.items()},
            "prediction_hz": len(predictions.since(now - 2.0)) / 2.0,
            "commands_safe_stop": {car: sum(1 for _, m in c.since(now - 2.0) if m.status != VehicleCommand.STATUS_OK)
                                   for car, c in commands.items()},
            "nodes": {node: {"uri": uri, "pid": answers(uri)} for node, uri in known.items()},
            "diagnostics": {},
        }
        for name in STATUSES:
            item = diagnostics.latest(name)
            if item is not None:
                state["diagnostics"][name] = {"level": item[2], "message": item[3], "values": item[4]}
        with open(out + ".tmp", "w") as handle:
            json.dump(state, handle)
        os.replace(out + ".tmp", out)
        time.sleep(WRITE_EVERY)


if __name__ == "__main__":
    main()
