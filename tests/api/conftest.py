"""Fixtures the API test modules share."""

from __future__ import annotations

import pytest

from tests.support.api import running_client, settings_for, sqlite_url


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    """A client of the app on a fresh SQLite store with the default test settings, per module.

    A module that needs other settings defines its own ``client``.
    """
    path = tmp_path_factory.mktemp("api") / "plans.sqlite3"
    with running_client(settings_for(sqlite_url(path))) as (_, c):
        yield c
