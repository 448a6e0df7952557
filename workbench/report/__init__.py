"""The paper's reproduction: ``workbench reproduce``'s walks, figures and results page, and the notebooks runner."""

__all__: list[str] = []
