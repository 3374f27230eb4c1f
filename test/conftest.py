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
