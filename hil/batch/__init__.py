"""Batch work on Dask: Monte Carlo sweeps of missions and batch identification.

- sweep: the sweep file (a base mission and the axes to vary) and the cases it names
- engine: the Dask client (a LocalCluster or a running scheduler) and one case as one task
- results: the table (CSV, Parquet), the grouped summary and the box plots
- ident: many sources identified as Dask tasks, and the pooled estimate
"""
