"""The FMU toolchain: what turns the components of `escmrac.fmus` into FMU archives.

* `build`: the Python FMUs (pythonfmu, with their bundled code: `bundle`; their Linux loader:
  `python_loader`; the FMI guard they ship: `guard`) and, with them, the native twins;
* `native_codegen` + `native_build`: the native (C) FMUs, FMI 2.0 and 3.0, for four platforms
  (the C headers of shared constants: `c_constants`);
* `modelica_build`: the FMUs compiled from the Modelica models;
* `compilers`: the one place that finds a C compiler.

Nothing here runs inside an FMU: the components (`slaves`, `models`, `hil`, `native/`,
`modelica/`) stay one level up.
"""
