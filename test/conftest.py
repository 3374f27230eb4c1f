"""Shared fixtures of the unit tests."""
import pytest

from kmdkl_racing.paths import default_track_path
from kmdkl_racing.track import Track
from kmdkl_racing.vehicle import VehicleModel, VehicleParams


@pytest.fixture(scope="session")
def track():
    return Track.from_yaml(default_track_path())


@pytest.fixture(scope="session")
def vehicle_params():
    return VehicleParams.from_yaml()


@pytest.fixture(scope="session")
def vehicle_model(vehicle_params):
    return VehicleModel(vehicle_params, dt=0.1, substeps=4)


@pytest.fixture
def one_torch_thread():
    """torch on one thread for the test (a batch must equal its members alone, and the cores are shared);
    torch is imported here, not at the top: the cars' Python 3.8 lane runs without it."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="session")
def old_prediction_class():
    """kmdkl_racing/TrajectoryPrediction as it was before the calibration fields (another md5sum),
    as rosbag hands back messages recorded with it."""
    genpy_dynamic = pytest.importorskip("genpy.dynamic", reason="needs the ROS set-up of `make test`")
    from kmdkl_racing.msg import TrajectoryPrediction

    own, dependencies = TrajectoryPrediction._full_text.split("\n" + "=" * 80 + "\n", 1)
    classes = genpy_dynamic.generate_dynamic("kmdkl_racing/TrajectoryPrediction",
                                             own.split("# Calibration")[0] + "\n" + "=" * 80 + "\n" + dependencies)
    return classes["kmdkl_racing/TrajectoryPrediction"]



# Under pytest-xdist (`make test` and `make unit`: `-n 2 --dist loadgroup --no-loadscope-reorder`):
# - a module's tests stay on one worker (an xdist_group per module), so that its module-scoped
#   fixtures (trained models, compiled solvers, generated races) are computed once, as in a serial run;
# - the rostests that launch the whole stack (group STACK_GROUP, marked in test/rostest/) run one at a
#   time: each needs more than one of the machine's two cores at real time; every other rostest (a
#   node or one car, with its own master on a free port and its own ROS_HOME) is a unit of its own;
# - on xdist's workers the whole-stack rostests come first, then the other rostests, then the modules
#   holding a slow test, so that the longest work starts at once and the workers end together (the
#   same order on every worker, as xdist requires). A serial run keeps pytest's order; no test
#   depends on the order.
ROSTEST_DIR = "test/rostest/"
STACK_GROUP = "ros_stack"


def _group(item):
    mark = item.get_closest_marker("xdist_group")
    if mark is None:
        return None
    return mark.args[0] if mark.args else mark.kwargs.get("name", "default")


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    import os

    module = {item: item.nodeid.split("::", 1)[0] for item in items}
    slow_modules = {module[item] for item in items if item.get_closest_marker("slow") is not None}
    for item in items:
        if _group(item) is None and not module[item].startswith(ROSTEST_DIR):
            item.add_marker(pytest.mark.xdist_group(module[item]))
    if not os.environ.get("PYTEST_XDIST_WORKER"):
        return

    def rank(item):
        if _group(item) == STACK_GROUP:
            return 0
        if module[item].startswith(ROSTEST_DIR):
            return 1
        return 2 if module[item] in slow_modules else 3

    items[:] = sorted(items, key=rank)  # stable: pytest's order within a rank
