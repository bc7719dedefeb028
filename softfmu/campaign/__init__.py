"""Batch validation campaigns: many runs of a scenario or an SSP with varied parameters,
in parallel (a local process pool or a Dask cluster), stored durably and resumable, with
acceptance criteria and a report.  See :mod:`.spec` for the campaign file."""
