"""The tests' PostgreSQL server (:mod:`service.postgres_server`): skipped without the package on a developer's
machine, a failure in CI (``CI=true``), where ``.ci/run`` installs it."""

from __future__ import annotations

import os

import pytest

from service.postgres_server import PostgresMissing, PostgresServer


def started_server() -> PostgresServer:
    """A started server, or the test skips (fails in CI) when PostgreSQL is missing."""
    try:
        return PostgresServer().start()
    except PostgresMissing as error:
        if os.environ.get("CI") == "true":
            pytest.fail(str(error))
        pytest.skip(str(error))
