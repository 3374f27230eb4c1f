"""The ROS master killed mid-race (docs/network-safety.md): rosmaster started here, then the race
(dead_master.launch) on it; once both cars race, the master is SIGKILLed.

1. The running nodes race on with their existing connections: none dies, both MPCCs keep commanding
   at 20 Hz, the EV keeps going, and the EV's diagnostics say the master is unreachable.
2. Two of the EV's inputs are then lost for good (its state exchange and predictor are killed:
   roslaunch respawns them, but without a master they cannot start, and say so): the EV brakes to a
   planned stop, with the reason in its diagnostics; no major collision.
3. A new master on the same port: the running nodes register again (its system state lists their
   topics).
"""
import json
import os
import signal
import socket
import subprocess
import time
import xmlrpc.client
from pathlib import Path

import pytest

from test_rostests import STACK

STARTUP_S = 400.0    # wall s: solver and model loading on a loaded machine
RACE_ON_S = 20.0     # wall s of racing without a master (10 s of sim time at half real time)
STOP_S = 40.0        # wall s for the EV to stop once its opponent inputs are gone
NODES = ["/sim", "/ego/estimator", "/ego/state_exchange", "/ego/predictor", "/ego/mpcc", "/ego/lap_timer",
         "/opp/estimator", "/opp/state_exchange", "/opp/mpcc", "/opp/lap_timer", "/track_publisher"]
KILLED = ["/ego/state_exchange", "/ego/predictor"]


def free_port():
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def read_state(path):
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def wait_for(path, condition, timeout, process=None):
    deadline, state = time.monotonic() + timeout, None
    while time.monotonic() < deadline:
        state = read_state(path) or state
        if state is not None and condition(state):
            return state
        if process is not None and process.poll() is not None:
            break
        time.sleep(0.5)
    return state


def alive(pid):
    try:
        with open("/proc/%d/stat" % pid) as stat:
            return stat.read().split(") ", 1)[1][0] not in "ZX"
    except (OSError, IndexError):
        return False


def start_master(port, env, log):
    master = subprocess.Popen(["rosmaster", "--core", "-p", str(port)], env=env, stdout=log, stderr=subprocess.STDOUT,
                              start_new_session=True)
    proxy = xmlrpc.client.ServerProxy("http://localhost:%d" % port)
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline:
        try:
            proxy.getPid("/test")
            return master
        except OSError:
            time.sleep(0.2)
    raise AssertionError("rosmaster did not start on port %d" % port)


def stop(process, sig=signal.SIGINT, timeout=30.0):
    if process is None or process.poll() is not None:
        return
    os.killpg(process.pid, sig)
    try:
        process.wait(timeout)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait(10.0)


pytestmark = STACK  # the whole stack (dead_master.launch includes sim_race.launch): one at a time


@pytest.mark.ros
@pytest.mark.slow
def test_a_race_survives_its_master_dying(tmp_path):
    if "ROS_PACKAGE_PATH" not in os.environ:
        pytest.fail("ROS is not set up: run the tests through `make test` (it sources env.sh)")
    port = free_port()
    env = dict(os.environ, ROS_MASTER_URI="http://localhost:%d" % port, ROS_HOME=str(tmp_path),
               ROS_LOG_DIR=str(tmp_path / "log"))
    out, launch_log = tmp_path / "state.json", tmp_path / "roslaunch.txt"
    master = launch = second = None
    with open(tmp_path / "rosmaster.txt", "w") as master_log, open(launch_log, "w") as log:
        try:
            master = start_master(port, env, master_log)
            launch = subprocess.Popen(["roslaunch", "kmdkl_racing", "dead_master.launch", "out:=%s" % out], env=env,
                                      stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
            state = wait_for(out, lambda s: s["racing"] and s["prediction_hz"] > 5.0
                             and all(node in s["nodes"] for node in NODES), STARTUP_S, launch)
            assert state and state["racing"] and state["prediction_hz"] > 5.0, \
                "the race did not start: %s" % launch_log.read_text()[-3000:]
            start = state["progress"]["ego"]
            state = wait_for(out, lambda s: s["progress"]["ego"] > start + 3.0, 60.0, launch)  # racing, not starting
            assert state["progress"]["ego"] > start + 3.0, "the EV does not race"
            pids = {node: state["nodes"][node]["pid"] for node in NODES}
            assert all(pids.values()), pids
            before = state

            # 1. the master dies: the race goes on
            os.killpg(master.pid, signal.SIGKILL)
            master.wait(10.0)
            time.sleep(RACE_ON_S)
            state = read_state(out)
            figures = {"without master": {"sim_s": state["sim_time"] - before["sim_time"],
                                          "ev_m": state["progress"]["ego"] - before["progress"]["ego"],
                                          "command_hz": state["command_hz"]}}
            print("DEADMASTER %s" % json.dumps(figures), flush=True)
            for node, pid in pids.items():
                assert alive(pid), "%s (pid %d) died with the master" % (node, pid)
                assert state["nodes"][node]["pid"] == pid, "%s does not answer on its URI: %s" % (node, state["nodes"][node])
            assert state["sim_time"] - before["sim_time"] > 5.0, "the simulated clock stopped with the master"
            assert state["progress"]["ego"] - before["progress"]["ego"] > 5.0, "the EV did not race on"
            for car in ("ego", "opp"):
                assert state["command_hz"][car] >= 18.0, "the %s MPCC commands at %.1f Hz" % (car, state["command_hz"][car])
            network = state["diagnostics"]["ego/mpcc: network"]
            assert network["level"] >= 1 and "ROS master unreachable" in network["message"], network
            assert state["majors"] == 0

            # 2. two inputs lost for good: the respawned nodes cannot start, the EV stops as planned
            for node in KILLED:
                os.kill(pids[node], signal.SIGKILL)
            lost_at = state["sim_time"]
            state = wait_for(out, lambda s: s["speed"]["ego"] < 0.05 and s["sim_time"] > lost_at + 3.0, STOP_S)
            mpcc = state["diagnostics"]["ego/mpcc: mpcc"]
            figures["inputs lost"] = {"stopped_after_sim_s": state["sim_time"] - lost_at, "ev_speed": state["speed"]["ego"],
                                      "mpcc": mpcc["message"], "safe_stop_commands_2s": state["commands_safe_stop"]["ego"]}
            print("DEADMASTER %s" % json.dumps(figures["inputs lost"]), flush=True)
            assert state["speed"]["ego"] < 0.05, "the EV did not stop without its opponent inputs: %s" % mpcc
            assert mpcc["level"] == 2 and "stop" in mpcc["message"], mpcc
            for node, pid in pids.items():
                if node not in KILLED:
                    assert alive(pid), "%s died" % node
            assert state["majors"] == 0 and state["non_finite"] == 0
            # rospy gives up on a master only after a while: the respawned nodes say why they do not start
            deadline = time.monotonic() + 60.0
            while "cannot reach the ROS master" not in launch_log.read_text() and time.monotonic() < deadline:
                time.sleep(0.5)
            text = launch_log.read_text()
            assert "cannot reach the ROS master" in text, "the respawned nodes did not say why they cannot start"
            assert "does not answer: racing on with the existing connections" in text
            for node, pid in pids.items():
                if node not in KILLED:
                    assert alive(pid), "%s died" % node
            assert read_state(out)["majors"] == 0

            # 3. a new master: the running nodes register again
            second = start_master(port, env, master_log)
            registered = {}
            deadline = time.monotonic() + 30.0
            while time.monotonic() < deadline:
                _, _, (publishers, subscribers, _) = xmlrpc.client.ServerProxy(
                    "http://localhost:%d" % port).getSystemState("/test")
                registered = {topic: nodes for topic, nodes in publishers}
                if all(node in registered.get(topic, []) for topic, node in (
                        ("/ego/command", "/ego/mpcc"), ("/opp/command", "/opp/mpcc"), ("/clock", "/sim"),
                        ("/ego/state", "/ego/estimator"), ("/opp/state", "/opp/estimator"))):
                    break
                time.sleep(0.5)
            figures["registered again"] = {topic: registered.get(topic) for topic in ("/ego/command", "/clock", "/ego/state")}
            print("DEADMASTER %s" % json.dumps(figures["registered again"]), flush=True)
            assert "/ego/mpcc" in registered.get("/ego/command", []), registered
            assert "/sim" in registered.get("/clock", []) and "/opp/mpcc" in registered.get("/opp/command", [])
            assert "/ego/estimator" in registered.get("/ego/state", [])
            (tmp_path / "dead_master.json").write_text(json.dumps(figures, indent=1))
        finally:
            stop(launch)
            stop(second, signal.SIGKILL)
            stop(master, signal.SIGKILL)
    text = launch_log.read_text()
    assert "was restarted: registered this node's" in text
