"""Fixtures of the shaft-model tests."""
from __future__ import annotations

import pytest

from maglev_shaft import ShaftModel, ShaftParameters


@pytest.fixture(scope="module")
def model() -> ShaftModel:
    return ShaftModel(ShaftParameters())
