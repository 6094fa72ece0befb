import math

import pytest

import mav2d
from mav2d.engine import model_records


@pytest.fixture(scope="session")
def seed():
    return mav2d.seed_scenario()


@pytest.fixture(scope="session")
def seed_flight(seed):
    return mav2d.simulate(seed)


@pytest.fixture(scope="session")
def seed_records(seed):
    return model_records(seed)


def hover_force(vehicle) -> float:
    return 0.5 * vehicle.mass * vehicle.gravity


__all__ = ["hover_force", "math"]
