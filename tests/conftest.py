"""Shared fixtures."""

from __future__ import annotations

import pytest

from halfcar_mj.params import named


@pytest.fixture(scope="session")
def code_params():
    """Appendix F parameter set."""
    return named("thesis_code")
