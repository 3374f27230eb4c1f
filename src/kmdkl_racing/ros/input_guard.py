"""Who may publish a node's inputs, and how fast (ROS-free: the decisions behind node_kit's checked
subscribers).

ROS 1 has no authentication: any process that reaches the master can publish `/ego/opponent/state`
(a second simulator, a teammate's `rosbag play` on the live master, a buggy node at kHz rates).
Each input of a control node therefore has a rule, its entry in the node's `inputs` section of
config/nodes.yaml (overridable per key as a private parameter, e.g. `~inputs/state/publishers`):

- `publishers`: the node names allowed to publish it (rospy's connection header `callerid`).
  An absolute name (`/sim`) is taken as it is, a relative one (`estimator`) is resolved in the
  node's namespace (`/ego/estimator`), and `{other}` stands for the other car's name
  (`/{other}/estimator` -> `/opp/estimator`). `*` admits anyone: an input whose driver no launch
  file names (a car's localisation and IMU drivers; simulation names `/sim`).
- `max_rate`: Hz of the ROS clock, per publisher: a token bucket holding BURST s of messages
  (at least MIN_BURST) refilled at that rate, so that what one publisher floods an input with at
  kHz costs the node a look-up per message (node_kit deserializes only what is admitted; rospy's
  receipt remains), and cannot starve the expected publisher of the same topic (it has a bucket
  of its own).

A message from a publisher not on the list is an intruder's: dropped and counted per intruder;
`rosbag play`'s node (`.../play_<digits>`, its anonymous name) is named as a replayed bag. A
message over the rate is dropped and counted per input and publisher. `status(now)` is the
diagnostics: ERROR while an intruder was heard in the last INTRUDER_RECENT s (naming it, the
topic and the count), WARN after that for the rest of the run (something was on the network) and
while an input is rate limited (in the last RATE_RECENT s, naming the topic, the publisher and its
rate), else OK. Not thread-safe by itself: the caller holds `lock` (node_kit does).
"""
import math
import re
import threading
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

from ..config_files import check_value
from ..errors import InputError

OK, WARN, ERROR = 0, 1, 2          # diagnostic_msgs/DiagnosticStatus levels
ANY = "*"                          # admits any publisher
OTHER = "{other}"                  # the other car's name in a publisher name
BURST = 0.25                       # s of messages a bucket holds ...
MIN_BURST = 3.0                    # ... and at least this many (a 10 Hz input delivered in a batch)
INTRUDER_RECENT = 5.0              # s: an intruder heard this recently makes the status ERROR
RATE_RECENT = 2.0                  # s: an input rate limited this recently makes the status WARN
MAX_TRACKED = 32                   # intruders (and rate-limited publishers) named; the rest are counted together
OTHERS = "(others)"
ROSBAG_PLAY = re.compile(r"(^|/)play_\d+$")  # rosbag play's anonymous node name
NAME = re.compile(r"^/?[A-Za-z{][A-Za-z0-9_{}]*(/[A-Za-z{][A-Za-z0-9_{}]*)*$")


def is_rosbag_play(publisher: str) -> bool:
    """Whether `publisher` is the node `rosbag play` starts (anonymous: /play_<digits>, in any namespace)."""
    return bool(ROSBAG_PLAY.search(publisher))


def describe(publisher: str) -> str:
    """The publisher's name as the diagnostics give it: a replayed bag is said to be one."""
    if is_rosbag_play(publisher):
        return "%s (rosbag play: a recorded bag replayed on the live master)" % publisher
    return publisher


def resolve_publisher(name: str, namespace: str, other: Optional[str], where: str) -> str:
    """`name` of an allow-list as a node name: `*`, absolute, `{other}` replaced by the other car's
    name, relative names in `namespace` (rospy.get_namespace(), e.g. "/ego/")."""
    if name == ANY:
        return ANY
    if not isinstance(name, str) or not name or not NAME.match(name) or "{" in name.replace(OTHER, ""):
        raise InputError("%s: %r is not a node name (absolute /name, relative name, /%s/name or %s)"
                         % (where, name, OTHER, ANY))
    if OTHER in name:
        if not other:
            raise InputError("%s: %r names the other car, but this node does not know it (set ~other)" % (where, name))
        name = name.replace(OTHER, other.strip("/"))
    if name.startswith("/"):
        return name
    return "/" + "/".join(part for part in (namespace.strip("/"), name) if part)


@dataclass(frozen=True)
class InputRule:
    """Who may publish one input (resolved node names, or ANY) and at most how fast (Hz, per publisher)."""

    publishers: Tuple[str, ...]
    max_rate: float

    @property
    def anyone(self) -> bool:
        return ANY in self.publishers

    def allows(self, publisher: str) -> bool:
        return self.anyone or publisher in self.publishers


def input_rules(section, expected: Sequence[str], where: str, namespace: str,
                other: Optional[str] = None) -> Dict[str, InputRule]:
    """The rules of a node's `inputs` section: one entry per name of `expected` (none missing, none
    unknown), each {publishers: [names], max_rate: Hz}; names resolved with `resolve_publisher`."""
    section = check_value(section, dict, where)
    # keys of a YAML mapping may be of any type: sorted by their text
    missing, unknown = sorted(set(expected) - set(section)), sorted(set(section) - set(expected), key=str)
    if missing or unknown:
        raise InputError("%s: %s%s%s; the inputs are %s" % (
            where, "missing input(s) %s" % missing if missing else "", "; " if missing and unknown else "",
            "unknown input(s) %s" % unknown if unknown else "", list(expected)))
    rules = {}
    for key in expected:
        here = "%s: %s" % (where, key)
        entry = check_value(section[key], dict, here)
        if set(entry) != {"max_rate", "publishers"}:
            raise InputError("%s must have exactly the keys max_rate and publishers, got %s"
                             % (here, sorted(entry, key=str)))
        names = check_value(entry["publishers"], Tuple[str, ...], here + ": publishers")
        if not names:
            raise InputError("%s: publishers is empty: every message would be dropped (use [%s] to admit anyone)"
                             % (here, ANY))
        rate = check_value(entry["max_rate"], float, here + ": max_rate")
        if rate <= 0.0:
            raise InputError("%s: max_rate must be positive (Hz), got %r" % (here, rate))
        resolved = tuple(dict.fromkeys(resolve_publisher(name, namespace, other, here + ": publishers")
                                       for name in names))
        rules[key] = InputRule(resolved, rate)
    return rules


class TokenBucket:
    """`rate` tokens a second up to `capacity`; each message takes one. The clock going back refills it."""

    def __init__(self, rate: float, capacity: float):
        self.rate, self.capacity = float(rate), float(capacity)
        self.tokens = self.capacity
        self.last: Optional[float] = None

    def take(self, now: float) -> bool:
        if self.last is None or now < self.last:
            self.tokens = self.capacity
        else:
            self.tokens = min(self.capacity, self.tokens + (now - self.last) * self.rate)
        self.last = now
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        return False


class RateMeter:
    """Messages in the last second of `now`, estimated from two one-second bins (the previous bin weighed by
    the part of it still inside the last second)."""

    def __init__(self):
        self.bin, self.count, self.previous = None, 0, 0

    def add(self, now: float) -> None:
        index = math.floor(now)
        if self.bin is None or index != self.bin:
            self.previous = self.count if self.bin is not None and index == self.bin + 1 else 0
            self.bin, self.count = index, 0
        self.count += 1

    def rate(self, now: float) -> float:
        if self.bin is None:
            return 0.0
        index, fraction = math.floor(now), now - math.floor(now)
        if index == self.bin:
            return self.previous * (1.0 - fraction) + self.count
        if index == self.bin + 1:
            return self.count * (1.0 - fraction)
        return 0.0


@dataclass
class Drop:
    """A message that was not used: why ("intruder" or "rate"), on which input, from whom; `first`: the
    first of a spell (the node logs it and updates its diagnostics at once)."""

    reason: str
    input: str
    publisher: str
    first: bool


class _Offender:
    def __init__(self):
        self.count, self.last, self.meter = 0, -math.inf, RateMeter()


@dataclass
class GuardReport:
    level: int
    message: str
    values: List[Tuple[str, str]]


class InputGuard:
    """The allow-lists and rate limits of one node's inputs (`rules`: input -> InputRule; `topics`:
    input -> the topic's resolved name, for the diagnostics)."""

    def __init__(self, rules: Dict[str, InputRule], topics: Optional[Dict[str, str]] = None):
        self.rules = dict(rules)
        self.topics = {key: (topics or {}).get(key, key) for key in self.rules}
        self.lock = threading.Lock()
        self.buckets: Dict[Tuple[str, str], TokenBucket] = {}
        self.meters: Dict[Tuple[str, str], RateMeter] = {}  # every allowed publisher's rate, for the diagnostics
        self.accepted: Dict[str, int] = dict.fromkeys(self.rules, 0)
        self.intruders: Dict[Tuple[str, str], _Offender] = {}
        self.limited: Dict[Tuple[str, str], _Offender] = {}
        self.last_now = -math.inf

    def admit(self, key: str, publisher: str, now: float) -> Optional[Drop]:
        """None when the message of input `key` from `publisher` (its callerid) at `now` (ROS time)
        may be used; else the Drop, counted."""
        if now < self.last_now - 0.1:  # the clock went back: the spells and buckets start again
            self._restart(now)
        self.last_now = now
        rule = self.rules[key]
        if not rule.allows(publisher):
            return self._offend(self.intruders, "intruder", key, publisher, now, INTRUDER_RECENT)
        bucket = self.buckets.get((key, publisher))
        if bucket is None:
            if len(self.buckets) >= 4 * MAX_TRACKED and rule.anyone:
                publisher = OTHERS  # anyone may publish: a stream of new names shares one bucket
                bucket = self.buckets.get((key, publisher))
            if bucket is None:
                bucket = self.buckets[(key, publisher)] = TokenBucket(rule.max_rate,
                                                                      max(MIN_BURST, rule.max_rate * BURST))
                self.meters[(key, publisher)] = RateMeter()
        self.meters[(key, publisher)].add(now)
        if not bucket.take(now):
            return self._offend(self.limited, "rate", key, publisher, now, RATE_RECENT)
        self.accepted[key] += 1
        return None

    def _offend(self, table, reason, key, publisher, now, recent) -> Drop:
        offender = table.get((key, publisher))
        if offender is None:
            if len(table) >= MAX_TRACKED:
                publisher = OTHERS
                offender = table.get((key, publisher))
            if offender is None:
                offender = table[(key, publisher)] = _Offender()
        first = now - offender.last > recent
        offender.count += 1
        offender.last = now
        offender.meter.add(now)
        return Drop(reason, key, publisher, first)

    def _restart(self, now: float) -> None:
        """The clock went back to `now`: fresh buckets; what was heard after `now` on the old clock counts as
        heard at `now` (an intruder heard just before the jump keeps the status ERROR a while)."""
        self.buckets.clear()
        self.meters.clear()
        for table in (self.intruders, self.limited):
            for offender in table.values():
                offender.last, offender.meter = min(offender.last, now), RateMeter()

    def dropped(self, reason: str = "intruder") -> Dict[Tuple[str, str], int]:
        """(input, publisher) -> messages dropped for `reason` ("intruder" or "rate")."""
        table = self.intruders if reason == "intruder" else self.limited
        return {item: offender.count for item, offender in table.items()}

    def report(self, now: float) -> GuardReport:
        recent_intruders, earlier_intruders, limited = [], [], []
        for (key, publisher), offender in sorted(self.intruders.items()):
            text = "%s on %s (%d dropped" % (describe(publisher), self.topics[key], offender.count)
            if now - offender.last <= INTRUDER_RECENT:
                recent_intruders.append(text + ")")
            else:
                earlier_intruders.append(text + ", last %.0f s ago)" % (now - offender.last))
        for (key, publisher), offender in sorted(self.limited.items()):
            if now - offender.last <= RATE_RECENT:
                meter = self.meters.get((key, publisher), offender.meter)
                limited.append("%s from %s at %.0f Hz over its %.0f Hz limit (%d dropped)" % (
                    self.topics[key], describe(publisher), meter.rate(now), self.rules[key].max_rate,
                    offender.count))
        if recent_intruders:
            level, message = ERROR, "intruder%s: %s" % ("s" if len(recent_intruders) > 1 else "",
                                                        "; ".join(recent_intruders))
        elif earlier_intruders or limited:
            level = WARN
            message = "; ".join((["rate limited: " + "; ".join(limited)] if limited else [])
                                + (["earlier intruder%s: %s" % ("s" if len(earlier_intruders) > 1 else "",
                                                                "; ".join(earlier_intruders))]
                                   if earlier_intruders else []))
        else:
            level, message = OK, "every input from its expected publishers, within its rate"
        values = []
        for key, rule in self.rules.items():
            topic = self.topics[key]
            values.append(("publishers of %s" % topic, "anyone" if rule.anyone else " ".join(rule.publishers)))
            values.append(("max rate of %s (Hz)" % topic, "%g" % rule.max_rate))
            values.append(("accepted on %s" % topic, str(self.accepted[key])))
        for (key, publisher), offender in sorted(self.intruders.items()):
            values.append(("intruder %s on %s" % (describe(publisher), self.topics[key]), str(offender.count)))
        for (key, publisher), offender in sorted(self.limited.items()):
            values.append(("rate limited %s from %s" % (self.topics[key], publisher), str(offender.count)))
        return GuardReport(level, message, values)
