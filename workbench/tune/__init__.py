"""Tuning the surface parameters with Ipopt: the frozen-time criterion and the orbital one."""

__all__: list[str] = []
