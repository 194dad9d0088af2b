"""Exit status 2 for the user's mistakes, 1 for what fails at run time (robot, network, database)."""

from __future__ import annotations

import pytest

from sayhi.cli import app, main
from sayhi.errors import (
    ConfigError,
    DatabaseError,
    DatasetError,
    ModelError,
    NetworkError,
    RobotError,
    RuntimeFailure,
    SayhiError,
    VideoError,
)
from sayhi.server import LLMUnavailable

FAILURES = [RobotError, NetworkError, DatabaseError, LLMUnavailable]
MISTAKES = [ConfigError, DatasetError, ModelError, VideoError]


@pytest.mark.parametrize("error", FAILURES + MISTAKES)
def test_main_exits_with_the_errors_status_and_one_line(error, capsys):
    @app.command("raise-for-test", hidden=True)
    def _raise() -> None:
        raise error("what went wrong")

    try:
        code = main(["raise-for-test"])
    finally:
        app.registered_commands.pop()
    err = capsys.readouterr().err
    assert code == (1 if error in FAILURES else 2)
    assert err.strip().splitlines() == ["error: what went wrong"]


def test_failures_and_mistakes_are_told_apart_by_the_hierarchy():
    for error in FAILURES:
        assert issubclass(error, RuntimeFailure) and error.exit_code == 1
    for error in MISTAKES:
        assert not issubclass(error, RuntimeFailure) and error.exit_code == 2
    assert SayhiError.exit_code == 2
    # the built-in classes they refine are kept, for callers that catch those
    assert issubclass(RobotError, ConnectionError) and issubclass(DatabaseError, ConnectionError)
    assert issubclass(NetworkError, OSError) and issubclass(ConfigError, ValueError)
