"""Running a system: the stepping algorithm (`algorithm`: Gauss-Seidel order, Jacobi), the FMUs
as slaves (`slave`, `fmu_cache`), the execution loop (`execution`), observers (`observers`:
recording, progress), the real-time timer (`realtime`) and how a variable is named (`names`:
``COMPONENT.VARIABLE``).

May import `..structure` (to open an SSP) and `..errors`; never the results, sweep or CLI layers.
"""
