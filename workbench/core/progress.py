"""One progress-callback shape for every long run: ``progress(Progress)``.

A callback receives a :class:`Progress` whose ``str`` is its message, so ``progress=print`` prints a log line and a
notebook or a progress bar reads ``done`` / ``total``. Walks report after each touchdown (``done`` steps of
``total``), the tuner after each start, ``reproduce`` and ``bench`` at each phase.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

__all__ = ["Progress", "ProgressCallback", "notify"]


@dataclass(frozen=True)
class Progress:
    """One report of a long run.

    Attributes
    ----------
    message : str
        What happened, one line (also ``str(progress)``).
    done, total : int or None
        Units finished and expected (steps of a walk, starts of the tuner), when counted.
    """

    message: str
    done: int | None = None
    total: int | None = None

    def __str__(self) -> str:
        return self.message


#: The type of a progress callback: called with one :class:`Progress`, its return value ignored.
ProgressCallback = Callable[[Progress], None]


def notify(progress: ProgressCallback | None, message: str, done: int | None = None,
           total: int | None = None) -> None:
    """Call ``progress`` (if any) with a :class:`Progress`.

    Parameters
    ----------
    progress : callable or None
        The callback; None: nothing happens.
    message : str
        One line.
    done, total : int, optional
        Units finished and expected.

    Examples
    --------
    >>> notify(print, "start 1/4 done", 1, 4)
    start 1/4 done
    >>> notify(None, "nobody listens")
    """
    if progress is not None:
        progress(Progress(message, done, total))
