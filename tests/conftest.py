"""Fixtures shared by every test; shared helpers are in helpers.py."""

import pytest

from brfcore import CoreParams
from brfcore.model import default_dictionary
from brfcore.model.images import bundled_image


@pytest.fixture(scope="session")
def params():
    return CoreParams()


@pytest.fixture(scope="session")
def dictionary():
    return default_dictionary()


@pytest.fixture(scope="session")
def camera():
    return bundled_image("camera")
