"""The other cars of a node when more than two cars race through ROS (ROS-free).

A car's nodes deal with every other car on the track: its state_exchange receives each one's state,
the EV's predictor predicts each one, each MPCC plans against each one. They are named by the node's
`~others` (comma-separated, "opp,opp2"; launch files pass it), else by `~other` (one car, the
head-to-head race as before), else the other of ego/opp of the node's namespace.

Topics stay those of the head-to-head race: every other car's checked state arrives on the car's one
`opponent/state` and every prediction on `opponent/prediction`, each message naming its car (the
VehicleState's and TrajectoryPrediction's `car_id`). A message without a car id (a publisher or bag
from before the field existed: one opponent) is the first other car's. One state_exchange publishes
all the other cars' states, so a subscriber's rate limit for them grows with their number
(`per_opponent_rates`).
"""
import re
from typing import Callable, Dict, Iterable, Optional, Sequence, Tuple

from ..errors import InputError
from . import topics

CAR_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


def parse_cars(value, where: str) -> Tuple[str, ...]:
    """Car names from a comma-separated string or a list: each a ROS name part, none twice."""
    if isinstance(value, str):
        names = [part.strip().strip("/") for part in value.split(",") if part.strip()]
    elif isinstance(value, (list, tuple)):
        names = [str(part).strip().strip("/") for part in value]
    else:
        raise InputError("%s must be car names, comma separated, got %r" % (where, value))
    bad = [name for name in names if not CAR_NAME.match(name)]
    if bad:
        raise InputError("%s: %s not a car name (a letter, then letters, digits or _)"
                         % (where, ", ".join(repr(name) for name in bad) + (" is" if len(bad) == 1 else " are")))
    twice = sorted({name for name in names if names.count(name) > 1})
    if twice:
        raise InputError("%s names %s more than once" % (where, ", ".join(twice)))
    return tuple(names)


def other_cars(get_param: Callable, car_id: str) -> Tuple[str, ...]:
    """The other cars of a node of car `car_id` (rospy.get_param): `~others`, else `~other`, else the
    other of ego/opp; an InputError when none can be told or the car is among them."""
    value = get_param("~others", "")
    if value:
        others = parse_cars(value, "~others")
    else:
        other = get_param("~other", "")
        if other:
            others = parse_cars(str(other), "~other")
        else:
            try:
                others = (topics.other_car(car_id),)
            except ValueError as error:
                raise InputError("%s; set ~other or ~others" % error)
    if not others:
        raise InputError("~others names no car")
    if car_id in others:
        raise InputError("~others names this car itself (%s)" % car_id)
    return others


def route(car_id: str, others: Sequence[str]) -> Optional[str]:
    """Which of `others` a message of `car_id` is of: that car; empty (one opponent, or recorded before
    messages named their car): the first; None: a car this node does not deal with."""
    if not car_id:
        return others[0]
    return car_id if car_id in others else None


def per_opponent_rates(section: Dict[str, dict], keys: Iterable[str], count: int) -> Dict[str, dict]:
    """The node's `inputs` setting with the max_rate of `keys` (inputs that carry every other car's
    messages from one publisher) multiplied by `count`, the number of other cars."""
    scaled = dict(section)
    for key in keys:
        rule = section.get(key)
        if isinstance(rule, dict) and isinstance(rule.get("max_rate"), (int, float)) and count > 1:
            scaled[key] = dict(rule, max_rate=float(rule["max_rate"]) * count)
    return scaled
