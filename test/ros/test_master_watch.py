"""What a node makes of the ROS master's answers (ros.master_watch), ROS-free."""
from kmdkl_racing.ros.master_watch import BACK, LOST, OK, RESTARTED, WARN, MasterWatch


def test_the_master_lost_back_and_restarted():
    watch = MasterWatch("http://base:11311")
    assert watch.observe(0.0, 100) is None and watch.reachable
    assert watch.report(0.0)[0] == OK
    assert watch.observe(1.0, None) == LOST and not watch.reachable
    assert watch.observe(2.0, None) is None  # said once
    level, message, values = watch.report(13.0)
    assert level == WARN and message.startswith("ROS master unreachable for 12 s: racing on with the existing connections")
    assert ("master unreachable for (s)", "12.0") in values and ("master", "http://base:11311") in values
    assert watch.observe(14.0, 100) == BACK and watch.last_outage == 13.0  # a network outage: the same master
    assert watch.observe(15.0, 100) is None
    assert watch.observe(16.0, None) == LOST
    assert watch.observe(20.0, 215) == RESTARTED and watch.pid == 215  # another master: register again
    assert (watch.losses, watch.restarts) == (2, 1)
    assert watch.observe(21.0, 215) is None and watch.report(21.0)[0] == OK


def test_a_master_first_seen_after_a_loss_is_taken_as_it_is():
    watch = MasterWatch()
    assert watch.observe(0.0, None) == LOST
    assert watch.observe(1.0, 7) == BACK and watch.pid == 7
    assert watch.observe(2.0, 8) == RESTARTED
