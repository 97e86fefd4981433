"""Shared fixtures."""

from __future__ import annotations

import pytest

from learig.plant_rt.params import ParamSet, load_params


@pytest.fixture(scope="session")
def params() -> ParamSet:
    """The shipped Table 1 parameter set."""
    return load_params()
