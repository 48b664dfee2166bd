"""The hardware-in-the-loop link: the versioned UDP protocol (`protocol`) shared by the
ThrustTubeAdapter FMU and the device side, and the device program (`emulator`).

The device side is not a master: it may import `escmrac.controllers` and `escmrac.fmus.models`,
never `escmrac.masters`.
"""
