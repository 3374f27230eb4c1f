"""The control loop's counts as mpcc_node writes them into its diagnostics, read back as race_monitor does."""
from kmdkl_racing.ros.diagnostics import BACKEND_KEY, PERIODS_KEY, SOLVES_KEY, loop_counts


def test_the_counts_of_an_mpcc_status_are_read_back():
    values = [(BACKEND_KEY, "ipopt"), ("%s converged" % SOLVES_KEY, "17"), ("%s rejected" % SOLVES_KEY, "2"),
              ("%s fresh" % PERIODS_KEY, "30"), ("%s safe_stop" % PERIODS_KEY, "1"), ("solve time p50 (ms)", "3.1"),
              ("%s garbled" % SOLVES_KEY, "n/a")]
    counts = loop_counts(values)
    assert counts["solver"] == {"converged": 17, "rejected": 2, "backend": "ipopt", "solves": 19}
    assert counts["supervisor"] == {"fresh": 30, "safe_stop": 1}


def test_a_status_without_loop_counts_is_none():
    assert loop_counts([("backend", "sqp"), ("solves", "3"), ("rate", "20")]) is None
