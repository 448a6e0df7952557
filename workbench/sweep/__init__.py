"""``workbench sweep``: specs, evaluating a point, the chunked store, the run on local processes or Dask, and the
robustness envelopes."""

__all__: list[str] = []
