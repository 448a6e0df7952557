"""Walking: options, the verdict rules applied, the two walk engines, the ``Walker``, ``WalkResult`` and TOML walk
configs."""

__all__: list[str] = []
