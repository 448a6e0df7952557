"""What both tuners' results share: tuned gains that ``save`` writes as the file ``simulate --gains`` reads."""

from __future__ import annotations

from pathlib import Path

from workbench.core.errors import ParameterError
from workbench.core.result import Result

__all__ = ["GainsResult"]


class GainsResult(Result):
    """A ``Result`` holding tuned gains (``gains``, a ``SurfaceGains`` or None when the search failed).

    Attributes
    ----------
    gains : SurfaceGains or None
        The tuned gains (set by the subclass).
    """

    gains: object

    def save(self, path) -> Path:
        """Write the tuned gains as JSON (``SurfaceGains.save``): the file ``simulate --gains`` reads.

        Parameters
        ----------
        path : str or os.PathLike
            The file; a failed search (``gains`` None) raises ``ParameterError`` and writes nothing.

        Returns
        -------
        pathlib.Path
            The file written.
        """
        if self.gains is None:
            raise ParameterError(f"`gains` is None: the search failed ({self.status}); nothing to save")
        return self.gains.save(path)
