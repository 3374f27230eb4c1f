#!/usr/bin/env python3
"""A soak race: the whole ROS stack racing lap after lap at real time for a long while (default 20 min),
to see whether anything drifts: each node's memory (RSS) and the missed periods.

Starts `roslaunch kmdkl_racing sim_race.launch` (no race_monitor: the race never ends by itself) on a
master of its own (a free port, its own ROS_HOME), and every --interval s of wall time samples
- each node's RSS and CPU time (/proc/<pid>/status and stat; the pids from the nodes' own getPid),
- the missed periods the control loops count (the MPCCs' and the predictor's `overruns` in their
  diagnostics), the MPCCs' commands and the predictions per second of sim time,
- the real-time factor reached, the load average and the major collisions.
At the end (or Ctrl-C) it prints and writes OUT/samples.csv (one row per node and sample),
OUT/loops.csv (one row per sample), OUT/summary.json and OUT/summary.md: per node the RSS at the end
of the warm-up (--warmup, default the first minute) and at the end, its growth in % and a least-squares
slope (MB/h) after the warm-up; per control loop the missed periods per interval and their trend (a
least-squares slope of the share missed per interval, % per 10 min). Not in CI (it takes its duration).

    python bench/soak.py [--minutes 20] [--interval 10] [--out results/soak] [--realtime]
"""
import argparse
import csv
import json
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import xmlrpc.client
from pathlib import Path

import numpy as np

REPOSITORY = Path(__file__).resolve().parents[1]
MISSED = {"ego mpcc": ("ego/mpcc: mpcc", 20.0), "opp mpcc": ("opp/mpcc: mpcc", 20.0),
          "ego predictor": ("ego/predictor: prediction", 10.0)}
COUNTED = {"ego mpcc": "/ego/command", "opp mpcc": "/opp/command", "ego predictor": "/ego/opponent/prediction",
           "ego estimator": "/ego/state"}
WATCHED = ("/sim", "/ego/estimator", "/ego/predictor", "/ego/mpcc", "/opp/mpcc")  # printed while it runs
TICKS = os.sysconf("SC_CLK_TCK")


class Transport(xmlrpc.client.Transport):
    def make_connection(self, host):
        connection = super().make_connection(host)
        connection.timeout = 2.0
        return connection


def proxy(uri):
    return xmlrpc.client.ServerProxy(uri, transport=Transport())


def free_port():
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def rss_kb(pid):
    try:
        text = Path("/proc/%d/status" % pid).read_text()
    except OSError:
        return None
    match = re.search(r"^VmRSS:\s+(\d+) kB", text, re.M)
    return int(match.group(1)) if match else None


def cpu_s(pid):
    try:
        fields = Path("/proc/%d/stat" % pid).read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / TICKS


def node_pids(master_uri):
    """node name -> pid of every node the master knows (rosout and this monitor left out)."""
    _, _, (publishers, subscribers, services) = proxy(master_uri).getSystemState("/soak")
    names = sorted({node for _, nodes in publishers + subscribers + services for node in nodes}
                   - {"/soak", "/rosout"})
    pids = {}
    for name in names:
        try:
            code, _, uri = proxy(master_uri).lookupNode("/soak", name)
            if code == 1:
                code, _, pid = proxy(uri).getPid("/soak")
                if code == 1:
                    pids[name] = int(pid)
        except Exception:  # noqa: BLE001 (starting or gone)
            continue
    return pids


def slope(x, y):
    """Least-squares slope of y over x (None with fewer than 3 points)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if len(x) < 3 or np.ptp(x) == 0.0:
        return None
    return float(np.polyfit(x, y, 1)[0])


class Monitor:
    """The ROS side: /diagnostics (overruns) and the counted topics, in a rospy node of this process."""

    def __init__(self):
        import rospy
        from diagnostic_msgs.msg import DiagnosticArray
        from kmdkl_racing.msg import Collision, TrajectoryPrediction, VehicleCommand, VehicleState

        self.rospy = rospy
        rospy.init_node("soak", disable_signals=True)
        self.lock = threading.Lock()
        self.overruns = {label: 0 for label in MISSED}
        self.counts = {label: 0 for label in COUNTED}
        self.majors = set()
        rospy.Subscriber("/diagnostics", DiagnosticArray, self._on_diagnostics, queue_size=100)
        types = {"/ego/command": VehicleCommand, "/opp/command": VehicleCommand, "/ego/state": VehicleState,
                 "/ego/opponent/prediction": TrajectoryPrediction}
        for label, topic in COUNTED.items():
            rospy.Subscriber(topic, types[topic], self._count, callback_args=label, queue_size=100)
        rospy.Subscriber("/sim/collisions", Collision, self._on_collision, queue_size=20)

    def _on_diagnostics(self, message):
        with self.lock:
            for status in message.status:
                for label, (name, _) in MISSED.items():
                    if status.name == name:
                        for item in status.values:
                            if item.key == "overruns":
                                match = re.match(r"(\d+)", item.value)
                                if match:
                                    self.overruns[label] = int(match.group(1))

    def _count(self, _message, label):
        with self.lock:
            self.counts[label] += 1

    def _on_collision(self, message):
        if message.severity == "major":
            with self.lock:
                self.majors.add(message.id)

    def sample(self):
        with self.lock:
            return self.rospy.get_time(), dict(self.overruns), dict(self.counts), len(self.majors)


def summarise(samples, loops, warmup_s, args, context):
    nodes = sorted({row["node"] for row in samples})
    summary = {"minutes": args.minutes, "interval_s": args.interval, "warmup_s": warmup_s, "context": context,
               "nodes": {}, "loops": {}}
    for node in nodes:
        rows = [row for row in samples if row["node"] == node and row["rss_kb"] is not None]
        after = [row for row in rows if row["wall_s"] >= warmup_s]
        if len(after) < 2:
            continue
        first, last = after[0], after[-1]
        growth = 100.0 * (last["rss_kb"] - first["rss_kb"]) / first["rss_kb"]
        per_s = slope([r["wall_s"] for r in after], [r["rss_kb"] for r in after])
        cpu = (last["cpu_s"] - first["cpu_s"]) / max(last["wall_s"] - first["wall_s"], 1e-9) \
            if last["cpu_s"] is not None and first["cpu_s"] is not None else None
        summary["nodes"][node] = {
            "pid_changed": len({row["pid"] for row in rows}) > 1,
            "rss_mb_after_warmup": round(first["rss_kb"] / 1024.0, 1), "rss_mb_end": round(last["rss_kb"] / 1024.0, 1),
            "rss_mb_max": round(max(r["rss_kb"] for r in after) / 1024.0, 1),
            "growth_pct": round(growth, 2),
            "slope_mb_per_h": None if per_s is None else round(per_s * 3600.0 / 1024.0, 2),
            "cpu_share": None if cpu is None else round(cpu, 3)}
    after = [row for row in loops if row["wall_s"] >= warmup_s]
    for label, (_, nominal) in MISSED.items():
        shares = [row["missed_share"][label] for row in after]
        per_10min = slope([row["wall_s"] for row in after], shares)
        summary["loops"][label] = {
            "missed": int(sum(row["missed"][label] for row in after)),
            "periods": int(round(sum(row["sim_dt"] for row in after) * nominal)),
            "missed_share_pct": round(100.0 * sum(row["missed"][label] for row in after)
                                      / max(1.0, sum(row["sim_dt"] for row in after) * nominal), 3),
            "worst_interval_pct": round(100.0 * max(shares or [0.0]), 2),
            "trend_pct_per_10min": None if per_10min is None else round(100.0 * per_10min * 600.0, 3),
            "rate_hz_mean": round(float(np.mean([row["rates"][label] for row in after])), 2) if after else None}
    summary["loops"]["ego estimator"] = {"rate_hz_mean": round(float(np.mean(
        [row["rates"]["ego estimator"] for row in after])), 2) if after else None}
    if after:
        summary["real_time_factor"] = round(sum(row["sim_dt"] for row in after)
                                            / max(sum(row["wall_dt"] for row in after), 1e-9), 3)
        summary["load_average_mean"] = round(float(np.mean([row["load1"] for row in after])), 2)
        summary["load_average_max"] = round(float(max(row["load1"] for row in after)), 2)
        summary["majors"] = after[-1]["majors"]
        summary["sim_s"] = round(loops[-1]["sim_time"] - loops[0]["sim_time"], 1)
        summary["wall_s"] = round(loops[-1]["wall_s"], 1)
    return summary


def markdown(summary):
    lines = ["# Soak race: %g min at real time" % summary["minutes"], "",
             "Wall %s s, sim %s s (real-time factor %s), load average mean %s max %s, major collisions %s." % (
                 summary.get("wall_s"), summary.get("sim_s"), summary.get("real_time_factor"),
                 summary.get("load_average_mean"), summary.get("load_average_max"), summary.get("majors")),
             "Sampled every %g s; growth and slope after the first %g s." % (summary["interval_s"], summary["warmup_s"]),
             "", "| node | RSS after warm-up (MB) | RSS at the end (MB) | max (MB) | growth | slope (MB/h) | CPU (cores) |",
             "|---|---|---|---|---|---|---|"]
    for node, row in summary["nodes"].items():
        lines.append("| %s | %s | %s | %s | %+.2f %% | %s | %s |" % (
            node, row["rss_mb_after_warmup"], row["rss_mb_end"], row["rss_mb_max"], row["growth_pct"],
            row["slope_mb_per_h"], row["cpu_share"]) + (" (restarted)" if row["pid_changed"] else ""))
    lines += ["", "| control loop | rate (Hz, sim) | missed periods | share | worst interval | trend (% per 10 min) |",
              "|---|---|---|---|---|---|"]
    for label, row in summary["loops"].items():
        if "missed" in row:
            lines.append("| %s | %s | %d of %d | %.3f %% | %.2f %% | %s |" % (
                label, row["rate_hz_mean"], row["missed"], row["periods"], row["missed_share_pct"],
                row["worst_interval_pct"], row["trend_pct_per_10min"]))
        else:
            lines.append("| %s | %s | - | - | - | - |" % (label, row["rate_hz_mean"]))
    context = summary["context"]
    lines += ["", "Started %s at commit %s; launch: `%s`." % (context["started"], context["commit"], context["launch"]),
              "Else running at the start (CPU share, command): " + "; ".join(context["others_start"]) + ".",
              "At the end: " + "; ".join(context["others_end"]) + "."]
    return "\n".join(lines) + "\n"


def others(own, group):
    """The busiest processes that are neither this soak's nor its launch's (process group `group`), with the
    share of a core each used since it started."""
    rows = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) in own:
            continue
        try:
            stat = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            if int(stat[2]) == group:
                continue
            command = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()
        except (OSError, IndexError):
            continue
        uptime = float(Path("/proc/uptime").read_text().split()[0])
        age = uptime - int(stat[19]) / TICKS
        if age > 5.0 and command:
            rows.append(((int(stat[11]) + int(stat[12])) / TICKS / age, command[:90]))
    return ["%.2f %s" % row for row in sorted(rows, reverse=True)[:6]]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=20.0, help="duration of the race (default 20)")
    parser.add_argument("--interval", type=float, default=10.0, help="s between samples (default 10)")
    parser.add_argument("--warmup", type=float, default=60.0, help="s after the race's start not in the growth (default 60)")
    parser.add_argument("--out", default=str(REPOSITORY / "results" / "soak"), help="output directory")
    parser.add_argument("--realtime", action="store_true",
                        help="the nodes at their SCHED_FIFO priorities, as on the car (default: normal priority, a "
                             "good neighbour on a shared machine)")
    parser.add_argument("--predictor", default="kmdkl")
    parser.add_argument("--policy", default="aggressive")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    home = Path(tempfile.mkdtemp(prefix="soak_"))
    port = free_port()
    master_uri = "http://localhost:%d" % port
    os.environ.update(ROS_MASTER_URI=master_uri, ROS_HOME=str(home), ROS_LOG_DIR=str(home / "log"))
    launch_args = ["predictor:=%s" % args.predictor, "policy:=%s" % args.policy, "monitor:=false",
                   "real_time_factor:=1.0", "realtime:=%s" % ("true" if args.realtime else "false")]
    command = ["roslaunch", "-p", str(port), "kmdkl_racing", "sim_race.launch"] + launch_args
    log = open(home / "roslaunch.txt", "w")
    launch = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    context = {"started": time.strftime("%Y-%m-%d %H:%M:%S"), "launch": " ".join(command[1:]),
               "commit": subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPOSITORY,
                                        stdout=subprocess.PIPE).stdout.decode().strip(),
               "cores": os.cpu_count(), "log": str(home / "roslaunch.txt")}
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    samples, loops = [], []
    try:
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline:
            try:
                proxy(master_uri).getPid("/soak")
                break
            except OSError:
                time.sleep(0.5)
        monitor = Monitor()
        deadline = time.monotonic() + 600.0
        while not stop.is_set() and time.monotonic() < deadline:  # the race starts when both MPCCs command
            _, _, counts, _ = monitor.sample()
            if counts["ego mpcc"] > 20 and counts["opp mpcc"] > 20:
                break
            time.sleep(1.0)
        pids = node_pids(master_uri)
        print("soak: racing; nodes %s" % ", ".join("%s %d" % item for item in sorted(pids.items())), flush=True)
        own = set(pids.values()) | {os.getpid(), launch.pid}
        context["others_start"] = others(own, launch.pid)
        start, previous = time.monotonic(), None
        while not stop.is_set() and time.monotonic() - start < 60.0 * args.minutes:
            wall = time.monotonic() - start
            sim_time, overruns, counts, majors = monitor.sample()
            for node, pid in sorted(node_pids(master_uri).items()):
                samples.append({"wall_s": round(wall, 2), "node": node, "pid": pid, "rss_kb": rss_kb(pid),
                                "cpu_s": cpu_s(pid)})
            row = {"wall_s": round(wall, 2), "sim_time": sim_time, "overruns": overruns, "counts": counts,
                   "majors": majors, "load1": float(Path("/proc/loadavg").read_text().split()[0])}
            if previous is not None:
                sim_dt, wall_dt = sim_time - previous["sim_time"], wall - previous["wall_s"]
                row.update(sim_dt=sim_dt, wall_dt=wall_dt,
                           missed={k: overruns[k] - previous["overruns"][k] for k in MISSED},
                           missed_share={k: (overruns[k] - previous["overruns"][k]) / max(1.0, sim_dt * MISSED[k][1])
                                         for k in MISSED},
                           rates={k: (counts[k] - previous["counts"][k]) / max(sim_dt, 1e-9) for k in COUNTED})
                loops.append(row)
                now = {sample["node"]: sample["rss_kb"] or 0 for sample in samples if sample["wall_s"] == row["wall_s"]}
                print("soak %6.0f s: sim %.0f s (x%.2f); RSS MB %s; missed %s; load %.1f" % (
                    wall, sim_time, sim_dt / max(wall_dt, 1e-9),
                    " ".join("%s %d" % (node, now[node] // 1024) for node in WATCHED if node in now),
                    row["missed"], row["load1"]), flush=True)
            previous = row
            stop.wait(max(0.0, args.interval - (time.monotonic() - start - wall)))
        context["others_end"] = others(own, launch.pid)
    finally:
        if launch.poll() is None:
            os.killpg(launch.pid, signal.SIGINT)
            try:
                launch.wait(60.0)
            except subprocess.TimeoutExpired:
                os.killpg(launch.pid, signal.SIGKILL)
        log.close()
    context.setdefault("others_end", [])
    context.setdefault("others_start", [])
    summary = summarise(samples, loops, args.warmup, args, context)
    with open(out / "samples.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, ["wall_s", "node", "pid", "rss_kb", "cpu_s"])
        writer.writeheader()
        writer.writerows(samples)
    with open(out / "loops.csv", "w", newline="") as handle:
        keys = ["wall_s", "sim_time", "sim_dt", "wall_dt", "load1", "majors"]
        writer = csv.writer(handle)
        writer.writerow(keys + ["missed %s" % k for k in MISSED] + ["rate %s (Hz)" % k for k in COUNTED])
        for row in loops:
            writer.writerow([row[k] for k in keys] + [row["missed"][k] for k in MISSED]
                            + ["%.2f" % row["rates"][k] for k in COUNTED])
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    text = markdown(summary)
    (out / "summary.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
