"""``workbench export``: the self-contained C library of the model, the controller and the stability quantities."""

__all__: list[str] = []
