"""Batch runs: the sweep specification (`spec`), the Dask runner (`runner`) and summary figures
(`plots`).

May import `..results`, `..cosim`, `..structure`, `..monolithic` and `..errors`.
"""
