"""The other cars of a node (ros.opponents): names, routing of messages by car id, rate limits."""
import pytest

from kmdkl_racing.errors import InputError
from kmdkl_racing.ros.opponents import other_cars, parse_cars, per_opponent_rates, route


def params(**values):
    return lambda name, default=None: values.get(name.lstrip("~"), default)


def test_others_come_from_others_then_other_then_the_pair():
    assert other_cars(params(others="opp, opp2,opp3"), "ego") == ("opp", "opp2", "opp3")
    assert other_cars(params(others=["opp", "/opp2"]), "ego") == ("opp", "opp2")
    assert other_cars(params(other="rival"), "ego") == ("rival",)
    assert other_cars(params(), "opp") == ("ego",)


@pytest.mark.parametrize("given, reason", [({"others": "opp,opp"}, "more than once"),
                                           ({"others": "opp,2fast"}, "not a car name"),
                                           ({"others": "opp,ego"}, "this car itself"), ({"other": ","}, "no car")])
def test_bad_others_are_refused_with_the_reason(given, reason):
    with pytest.raises(InputError, match=reason):
        other_cars(params(**given), "ego")


def test_a_car_outside_the_pair_must_name_its_others():
    with pytest.raises(InputError, match="set ~other"):
        other_cars(params(), "opp2")
    with pytest.raises(InputError, match="car names"):
        parse_cars(3, "~others")


def test_messages_route_to_their_car_and_unnamed_ones_to_the_first():
    others = ("opp", "opp2")
    assert route("opp2", others) == "opp2"
    assert route("", others) == "opp"
    assert route("stranger", others) is None


def test_rate_limits_grow_with_the_cars_one_publisher_carries():
    section = {"opponent_state": {"publishers": ["state_exchange"], "max_rate": 250.0},
               "state": {"publishers": ["estimator"], "max_rate": 250.0}}
    scaled = per_opponent_rates(section, ["opponent_state"], 3)
    assert scaled["opponent_state"] == {"publishers": ["state_exchange"], "max_rate": 750.0}
    assert scaled["state"] is section["state"] and section["opponent_state"]["max_rate"] == 250.0
    assert per_opponent_rates(section, ["opponent_state"], 1) == section
