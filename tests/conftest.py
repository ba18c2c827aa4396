"""Shared fixtures: the real pbdlib files shipped in tests/data, installed as ``dbnimit data fetch`` does."""

from __future__ import annotations

from pathlib import Path

import pytest

PBDLIB_FIXTURE = Path(__file__).parent / "data" / "pbdlib"


@pytest.fixture(scope="session")
def pbdlib_data(tmp_path_factory) -> Path:
    """The converted pbdlib folder (reach_target and letters A, G) from the upstream files in tests/data."""
    from dbnimit.datasets import pbdlib_source

    return pbdlib_source.fetch(tmp_path_factory.mktemp("cache"), letters="AG", source=PBDLIB_FIXTURE, progress=False)
