"""Analyses built from walks: push recovery, push envelopes and model-error sweeps, a gain set's stability report and
the comparison of gain sets."""

__all__: list[str] = []
