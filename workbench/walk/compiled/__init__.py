"""The compiled walk engine: the whole hybrid loop generated as C with a Rosenbrock driver (``csrc/``), and its
variational equations."""

__all__: list[str] = []
