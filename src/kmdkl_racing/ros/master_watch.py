"""What a node knows of the ROS master while it runs (ROS-free: the decisions of node_kit's watch).

A node talks to the master only to start (registration, parameters) and to find new peers; the
TCPROS connections it has keep working without it. So a master that dies mid-race (the base
station's laptop) does not stop a car: every node races on with the connections it has. What is
lost: a node that dies now cannot be restarted (roslaunch respawns it, but it cannot register or
read its parameters), a connection that breaks cannot be made again, and new tools (rostopic,
rviz, rosbag record) find nothing. An input lost that way is handled as any lost input (the MPCC
brakes to a planned stop, saying why).

node_kit asks the master for its pid every PERIOD s of wall time (with a short timeout) and feeds
`observe` the answer (None: no answer). The watch says what changed: "lost" (the master stopped
answering), "back" (the same master answers again: a network outage, nothing to redo) or
"restarted" (another master answers: it knows none of this node's topics, which node_kit then
registers again; its parameter server is empty, which no node can repair: the operator restarts
the launch files before the next heat, docs/network-safety.md). `report` is the diagnostics' part.
"""
from typing import List, Optional, Tuple

OK, WARN = 0, 1
PERIOD = 1.0   # s between two looks at the master
TIMEOUT = 0.5  # s a look waits for the answer

LOST, BACK, RESTARTED = "lost", "back", "restarted"


class MasterWatch:
    def __init__(self, uri: str = ""):
        self.uri = uri
        self.pid: Optional[int] = None          # the pid of the master this node registered with
        self.lost_since: Optional[float] = None
        self.losses = 0
        self.restarts = 0
        self.last_outage = 0.0                  # s the last outage lasted

    @property
    def reachable(self) -> bool:
        return self.lost_since is None

    def observe(self, now: float, pid: Optional[int]) -> Optional[str]:
        """The master's answer at `now` (monotonic s): its pid, or None when it did not answer; the event."""
        if pid is None:
            if self.lost_since is None:
                self.lost_since = now
                self.losses += 1
                return LOST
            return None
        was_lost = self.lost_since is not None
        if was_lost:
            self.last_outage, self.lost_since = now - self.lost_since, None
        if self.pid is None:
            self.pid = pid
            return BACK if was_lost else None
        if pid != self.pid:
            self.pid = pid
            self.restarts += 1
            return RESTARTED
        return BACK if was_lost else None

    def down_for(self, now: float) -> float:
        return 0.0 if self.lost_since is None else now - self.lost_since

    def report(self, now: float) -> Tuple[int, str, List[Tuple[str, str]]]:
        """(level, message, values): WARN while the master does not answer."""
        values = [("master", self.uri or "?"), ("master reachable", "yes" if self.reachable else "no"),
                  ("master losses", str(self.losses)), ("master restarts", str(self.restarts))]
        if self.reachable:
            return OK, "", values
        values.append(("master unreachable for (s)", "%.1f" % self.down_for(now)))
        return WARN, ("ROS master unreachable for %.0f s: racing on with the existing connections (a node that "
                      "dies cannot restart)" % self.down_for(now)), values
