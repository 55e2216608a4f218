"""The tiny campaign flown once per session on the embedded cluster: the reference the other sweeps must equal."""

import pytest

from gcs.cli import main
from tests.campaign.support import write_campaign


@pytest.fixture(scope="session")
def sweep_folder(tmp_path_factory):
    return tmp_path_factory.mktemp("sweep")


@pytest.fixture(scope="session")
def two_workers(sweep_folder):
    """The results folder of the tiny campaign flown on an embedded cluster of two workers."""
    campaign = write_campaign(sweep_folder)
    assert main(["sweep", str(campaign), "--out", str(sweep_folder / "two"), "--workers", "2"]) == 0
    return sweep_folder / "two"
