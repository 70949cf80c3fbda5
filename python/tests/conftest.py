import pathlib

import pytest

#: The checkout the package is tested from (its scenarios, campaigns and policies).
ROOT = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture
def root():
    return ROOT
