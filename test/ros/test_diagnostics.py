"""The release in every node's statuses; the control loop's counts as mpcc_node writes them into its
diagnostics, read back as race_monitor does."""
from kmdkl_racing.release import VERSION
from kmdkl_racing.ros.diagnostics import (BACKEND_KEY, PERIODS_KEY, RELEASE_KEY, SOLVES_KEY, loop_counts,
                                          stamp_release)


class _Status:
    """diagnostic_updater's DiagnosticStatusWrapper as far as the stamp uses it."""

    def __init__(self, name):
        self.name, self.values = name, []

    def add(self, key, value):
        self.values.append((key, value))


class _Updater:
    def __init__(self):
        self.published = []

    def publish(self, message):
        self.published.append(message)


def test_every_status_a_stamped_updater_publishes_carries_the_release_once():
    updater = _Updater()
    assert stamp_release(updater) is updater
    first, second = _Status("mpcc"), _Status("estimate")
    updater.publish([first, second])  # what force_update publishes: every task's status
    updater.publish(_Status("starting"))  # addedTaskCallback's single status
    assert first.values == second.values == [(RELEASE_KEY, VERSION)]
    assert updater.published[1].values == [(RELEASE_KEY, VERSION)] and len(updater.published) == 2
    assert loop_counts(first.values) is None  # the release is no loop count


def test_the_counts_of_an_mpcc_status_are_read_back():
    values = [(BACKEND_KEY, "ipopt"), ("%s converged" % SOLVES_KEY, "17"), ("%s rejected" % SOLVES_KEY, "2"),
              ("%s fresh" % PERIODS_KEY, "30"), ("%s safe_stop" % PERIODS_KEY, "1"), ("solve time p50 (ms)", "3.1"),
              ("%s garbled" % SOLVES_KEY, "n/a")]
    counts = loop_counts(values)
    assert counts["solver"] == {"converged": 17, "rejected": 2, "backend": "ipopt", "solves": 19}
    assert counts["supervisor"] == {"fresh": 30, "safe_stop": 1}


def test_a_status_without_loop_counts_is_none():
    assert loop_counts([("backend", "sqp"), ("solves", "3"), ("rate", "20")]) is None
