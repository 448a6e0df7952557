"""One result vocabulary: what every result of the workbench says about itself, defined once.

A walk, a tune, a Floquet linearisation, an export, a sweep and the analyses each return a :class:`Result`, and every
one of them answers the same questions by the same names:

- ``status`` (str): how it ended, a short key in the result's own terms (a walk's verdict, Ipopt's return status,
  ``"stable"``, ...);
- ``success`` (bool): whether it reached what was asked for (the steps walked, gains found, a stable cycle, ...);
- ``message`` (str): one line saying what happened, for a person;
- ``wall_time_s`` (float): the seconds it took;
- ``summary()``: a dict that strict JSON accepts (``json.dumps(..., allow_nan=False)``: NaN and infinities are None,
  numpy values plain, see ``workbench.core.fileio.json_safe``), the four above first;
- ``report()``: the same as text for a person (several lines allowed; by default one line per key of ``summary()``);
- ``save(path)``, where a result can be saved: writes it and returns the path written.

A failure the result can describe (a fall, a search with no converged start) is a result with ``success`` False,
never an exception.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

from workbench.core.fileio import json_safe

__all__ = ["Result", "CompletedResult", "VOCABULARY", "one_line"]

#: The names every result has, in the order ``summary()`` starts with them.
VOCABULARY = ("status", "success", "message", "wall_time_s")


def one_line(text: str) -> str:
    """``text`` with its whitespace runs (newlines included) collapsed to single spaces: a ``message``.

    Parameters
    ----------
    text : str
        Any text.

    Returns
    -------
    str
        One line, stripped.

    Examples
    --------
    >>> one_line("no start converged:\\n  Infeasible_Problem_Detected")
    'no start converged: Infeasible_Problem_Detected'
    """
    return " ".join(str(text).split())


class Result:
    """The base of every result: ``status``, ``success``, ``message``, ``wall_time_s``, ``summary()``, ``report()``.

    A subclass (usually a dataclass) provides the four attributes, as fields or properties, and its own numbers by
    overriding :meth:`summary` with ``return self._summary({...})``; :meth:`report` formats the summary unless the
    subclass has a better text. Those that can be written to a file also have ``save(path)``, which returns the path
    written.

    Attributes
    ----------
    status : str
        How it ended, a short key (each result documents its values).
    success : bool
        Whether it reached what was asked for.
    message : str
        One line for a person.
    wall_time_s : float
        Seconds it took.
    kind : str
        What the result is, the first word of :meth:`report` (class attribute).
    """

    status: str
    success: bool
    message: str
    wall_time_s: float
    kind: ClassVar[str] = "result"

    def headline(self) -> dict[str, Any]:
        """The vocabulary's four values, plain.

        Returns
        -------
        dict
            ``status``, ``success``, ``message`` (one line) and ``wall_time_s`` (None if not finite).
        """
        wall = float(self.wall_time_s)
        return {"status": str(self.status), "success": bool(self.success), "message": one_line(self.message),
                "wall_time_s": wall if math.isfinite(wall) else None}

    def _summary(self, numbers: dict[str, Any]) -> dict[str, Any]:
        """:meth:`headline` followed by ``numbers``, made JSON-safe (what a subclass's ``summary`` returns)."""
        return json_safe({**self.headline(), **numbers})

    def summary(self) -> dict[str, Any]:
        """The headline numbers, for strict JSON (no NaN or infinity; numpy values plain).

        Returns
        -------
        dict
            ``status``, ``success``, ``message``, ``wall_time_s``, then the result's own numbers.
        """
        return self._summary({})

    def report(self) -> str:
        """:meth:`summary` as text for a person.

        Returns
        -------
        str
            ``<kind>: <status>: <message>``, then one indented ``key: value`` line per other key of the summary.
        """
        s = self.summary()
        lines = [f"{self.kind}: {s['status']}: {s['message']}"]
        for key, value in s.items():
            if key in ("status", "success", "message"):
                continue
            if key == "wall_time_s" and value is not None:
                value = f"{value:.3f}"
            lines.append(f"  {key}: {value}")
        return "\n".join(lines)


class CompletedResult(Result):
    """A ``Result`` of a run that always goes to its end: what fails inside it (a walk that falls among many) is
    its data, and what stops it is an exception. ``status`` is ``"completed"`` and ``success`` True.

    Attributes
    ----------
    status : str
        ``"completed"``.
    success : bool
        True.
    """

    status = "completed"
    success = True
