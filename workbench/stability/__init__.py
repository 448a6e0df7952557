"""Stability: Routh-Hurwitz, the frozen-time analysis of section 5, gain-space slices, and the walking cycle's step-to-
step map (finite differences and exact)."""

__all__: list[str] = []
