#!/usr/bin/env python3
"""A flood of one topic, in a process of its own (race_flood_check.py starts it): republishes the newest
message of SOURCE (where the check node relays the topic's real messages) on TOPIC at HZ (wall) for
SECONDS, once CONNECTIONS subscribers of TOPIC are connected (or after 5 s), then prints
{"sent", "flood_hz", "sim_start", "sim_end"} as JSON. Its own process, so that it neither receives its own flood (it does not
subscribe TOPIC) nor shares the check node's interpreter. It runs at SCHED_FIFO PRIORITY (below the
car's control nodes, 10 to 30, above everything else) where it may: on a machine loaded by other jobs a
normal-priority Python publisher does not reach 2 kHz, and the test is about a flood that does.
    flooder.py TOPIC PACKAGE/TYPE SOURCE HZ SECONDS CONNECTIONS"""
import json
import sys
import time

import rospy
import roslib.message

from kmdkl_racing import realtime

NAME = "race_flood_check_flooder"
PRIORITY = 5


def main():
    topic, type_name, source = sys.argv[1:4]
    hz, seconds, connections = float(sys.argv[4]), float(sys.argv[5]), int(sys.argv[6])
    rospy.init_node(NAME, disable_signals=True)
    message_type = roslib.message.get_message_class(type_name)
    latest = []
    rospy.Subscriber(source, message_type, lambda message: latest.append(message) if not latest else
                     latest.__setitem__(0, message), queue_size=1)
    publisher = rospy.Publisher(topic, message_type, queue_size=200)
    try:
        realtime.set_fifo(PRIORITY)
    except (OSError, ValueError) as error:
        sys.stderr.write("flooder: at normal priority (%s)\n" % error)
    deadline = time.monotonic() + 30.0
    while not latest and time.monotonic() < deadline:
        time.sleep(0.01)
    deadline = time.monotonic() + 5.0
    while publisher.get_num_connections() < connections and time.monotonic() < deadline:
        time.sleep(0.01)
    sent, start, sim_start = 0, time.monotonic(), rospy.get_time()
    while latest and time.monotonic() - start < seconds:
        publisher.publish(latest[0])  # the newest real message: valid-looking
        sent += 1
        delay = start + sent / hz - time.monotonic()
        if delay > 0.0:
            time.sleep(delay)
    elapsed, sim_end = time.monotonic() - start, rospy.get_time()
    print(json.dumps({"sent": sent, "flood_hz": sent / elapsed if elapsed > 0 else 0.0, "sim_start": sim_start,
                      "sim_end": sim_end}), flush=True)
    rospy.signal_shutdown("done")


if __name__ == "__main__":
    main()
