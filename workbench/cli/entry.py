"""The ``workbench`` console script and ``python -m workbench``: Ctrl-C from the first instant is one line and exit
130. Python runs this before anything heavy is imported; ``main`` restores the ordinary KeyboardInterrupt once it
guards the run itself."""

import os
import signal
import sys

__all__ = ["run"]


def _interrupted(signum, frame):  # noqa: ARG001 - a signal handler's signature
    sys.stderr.write("workbench: interrupted\n")
    sys.stderr.flush()
    os._exit(130)


def run() -> None:
    """Run the command line with ``sys.argv`` and exit with its status."""
    signal.signal(signal.SIGINT, _interrupted)
    from workbench.cli.main import main

    sys.exit(main())
