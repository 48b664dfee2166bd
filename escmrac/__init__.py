"""ESC-MRAC of MIMO systems for constrained robotic motion, as FMI co-simulation components.

The subpackages map the repository's top-level folders: ``escmrac.controllers`` (the method,
pure numpy), ``escmrac.fmus`` (models and FMU slaves), ``escmrac.masters`` (co-simulation).
"""

__version__ = "0.1.0"
