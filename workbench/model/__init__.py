"""The robot as symbolic functions: Table I's parameters, the Lagrangian model, the impact map, the reference gait, the
sliding-mode law, the closed loop and the reduced system on s = 0."""

__all__: list[str] = []
