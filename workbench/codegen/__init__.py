"""Compiling CasADi functions to C: the hash-keyed build cache and the C source helpers."""

__all__: list[str] = []
