"""SSP files -> systems: reading (`reader`), checking (`check`), units (`units`), the archive
and XML safety limits (`safety`), writing the shipped systems (`writer`; `shipped`: where they
live) and swapping a component (`swap`).

Owns everything about a system's *description*; runs nothing. May import `..errors`,
`escmrac.fmus` (to build the FMUs the writer packs) and `escmrac.controllers` (presets).
"""
