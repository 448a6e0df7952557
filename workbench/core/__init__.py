"""Foundations every layer uses: the exceptions, input checks, the packed vectors' layout (and the compiled driver's
ABI), the walk verdict's vocabulary, progress callbacks and atomic files."""

__all__: list[str] = []
