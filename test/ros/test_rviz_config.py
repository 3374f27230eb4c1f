"""config/race.rviz shows what the nodes publish: both robot models, both odometries with covariance,
the plans and the predicted mean as paths, the ellipses, the lap times; the second and third OV of a
multi-opponent race (sim_race.launch opponents:=) by their plans and footprints."""
import yaml

from kmdkl_racing.paths import config_path
from kmdkl_racing.ros import topics


def displays():
    return yaml.safe_load(config_path("race.rviz").read_text())["Visualization Manager"]["Displays"]


def test_every_display_reads_a_topic_the_package_publishes():
    published = {topics.car_topic(car, name) for car in topics.CARS + ("opp2", "opp3")
                 for name in (topics.ODOM, topics.PLAN_PATH, topics.PLAN_MARKERS, topics.PREDICTION_PATH,
                              topics.PREDICTION_MARKERS, topics.LAP_MARKER)} | {"/" + topics.TRACK_MARKERS}
    for display in displays():
        topic = display.get("Topic") or display.get("Marker Topic")
        if topic is not None:
            assert topic in published, "%s reads %s, which nothing publishes" % (display["Name"], topic)


def test_both_robot_models_odometries_and_paths_are_shown():
    by_class = {}
    for display in displays():
        by_class.setdefault(display["Class"], []).append(display)
    assert {d["Robot Description"] for d in by_class["rviz/RobotModel"]} == {"/ego/robot_description",
                                                                             "/opp/robot_description"}
    assert all(d["TF Prefix"] == "" for d in by_class["rviz/RobotModel"])  # the URDF's links carry the car's name
    odometry = by_class["rviz/Odometry"]
    assert {d["Topic"] for d in odometry} == {"/ego/odom", "/opp/odom"}
    assert all(d["Covariance"]["Value"] and d["Covariance"]["Position"]["Value"] for d in odometry)
    assert {d["Topic"] for d in by_class["rviz/Path"]} == {"/ego/plan_path", "/opp/plan_path",
                                                          "/ego/opponent/prediction_path"}


def test_the_further_opponents_show_their_plans_and_footprints():
    shown = {display["Marker Topic"]: display["Enabled"] for display in displays()
             if display["Class"] == "rviz/MarkerArray"}
    assert shown["/opp2/plan_markers"] and shown["/opp3/plan_markers"]
    assert shown["/ego/opponent/prediction_markers"]  # every OV's ellipses, one namespace each
