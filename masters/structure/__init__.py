"""SSP files -> systems: reading (`reader`), checking (`check`), units (`units`), the archive
and XML safety limits (`safety`), the shipped systems (`systems`: their spec; `writer`: their
files; `packer`: their archives; `shipped`: where they live) and swapping a component (`swap`).

Owns everything about a system's *description*; runs nothing. May import `..errors`,
`escmrac.fmus` (to build the FMUs the packer packs) and `escmrac.controllers` (presets).
"""
