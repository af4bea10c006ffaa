"""pytest plugin: `--hil-port PORT` runs the bench tests on a real robot.

Without the option the bench tests spawn the emulator on a pty.
"""

from __future__ import annotations

import pytest


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("amos-hil")
    group.addoption(
        "--hil-port",
        default=None,
        help="serial port of a real AMOS II MBoard (e.g. /dev/ttyUSB0); default: spawn the emulator",
    )


@pytest.fixture
def hil_port(request: pytest.FixtureRequest) -> str | None:
    """The real robot's port given with --hil-port, or None for the emulator."""
    return request.config.getoption("--hil-port")
