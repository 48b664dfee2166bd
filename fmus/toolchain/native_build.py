"""Build the native (C) FMUs: FMI 2.0 and FMI 3.0 co-simulation, sources + binaries for four platforms.

Every model of :data:`escmrac.fmus.toolchain.native_codegen.MODELS` is compiled from ``fmus/native/``
(``include/``, ``src/``, ``<Model>/config.h`` + ``model.c``) with ``python -m ziglang cc``
(the ``ziglang`` package: one pip-installed compiler that cross-compiles to every target), for

    FMI 2.0  binaries/linux64 (.so)       binaries/win64 (.dll)         binaries/darwin64 (.dylib)
    FMI 3.0  binaries/x86_64-linux        binaries/x86_64-windows       binaries/x86_64-darwin
             binaries/aarch64-darwin

FMI 2.0 has one macOS folder, ``darwin64``: it holds the x86_64 build (Apple silicon runs it
through Rosetta 2; FMI 3.0 has both). Without zig the system ``cc`` builds the Linux binary only.
Symbols are hidden except the FMI functions (``-fvisibility=hidden``; the FMI headers mark
those default/dllexport); ``-ffp-contract=off`` keeps every platform's arithmetic that of the C
source (no fused multiply-add), so all binaries give the Python twin's results.

Each FMU carries its sources in a flat ``sources/`` (FMI 2.0: ``<SourceFiles>`` in the
modelDescription; FMI 3.0: ``sources/buildDescription.xml``), so
``cc -std=c99 -O2 -ffp-contract=off -shared -fPIC -fvisibility=hidden -o Plant.so sources/*.c -lm``
rebuilds the binary from the FMU alone (docs/fmus.md has the command for each platform).

Binaries are cached by the hash of their sources, flags and compiler (``ESCMRAC_NATIVE_CACHE``,
default ``~/.cache/escmrac/native``), so rebuilding unchanged FMUs only re-zips them.
"""

from __future__ import annotations

import functools
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

from ..atomic import write_atomic
from . import compilers
from .native_codegen import FMI_HEADERS, HEADERS, MODELS, NATIVE_DIR, generated_files, model_sources


@dataclass(frozen=True)
class Platform:
    zig_target: str
    extension: str
    folder: dict  # FMI version -> binaries folder name


PLATFORMS = (
    Platform("x86_64-linux-gnu.2.17", ".so", {2: "linux64", 3: "x86_64-linux"}),
    Platform("x86_64-windows-gnu", ".dll", {2: "win64", 3: "x86_64-windows"}),
    # the version in a macOS triple is the deployment target (the Mach-O's minos): zig's default is
    # its own newest SDK (macOS 15), which older Macs refuse to load
    Platform("x86_64-macos.10.13", ".dylib", {2: "darwin64", 3: "x86_64-darwin"}),
    Platform("aarch64-macos.11.0", ".dylib", {3: "aarch64-darwin"}),
)

CFLAGS = (
    "-std=c99",
    "-O2",
    "-g0",
    "-ffp-contract=off",
    "-fvisibility=hidden",
    "-Wall",
    "-Wextra",
    "-Werror",
    "-Wno-unused-parameter",
)
#: The documented rebuild command per platform (docs/fmus.md), run in the unzipped FMU's folder.
REBUILD_COMMANDS = {
    "linux": "cc -std=c99 -O2 -ffp-contract=off -shared -fPIC -fvisibility=hidden -o {id}.so sources/*.c -lm",
    "darwin": "cc -std=c99 -O2 -ffp-contract=off -dynamiclib -fvisibility=hidden "
    "-install_name @rpath/{id}.dylib -o {id}.dylib sources/*.c",
    "windows": "python -m ziglang cc -target x86_64-windows-gnu -std=c99 -O2 -ffp-contract=off -shared "
    "-o {id}.dll sources/*.c",
}


class NativeBuildError(RuntimeError):
    """A native FMU could not be compiled (message names the model, target and compiler output)."""


def _cache_root() -> Path:
    env = os.environ.get("ESCMRAC_NATIVE_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "escmrac" / "native"


def zig_command() -> list[str] | None:
    """``[python, -m, ziglang]`` when the ziglang package is installed, else None (`compilers.zig`)."""
    return compilers.zig()


def source_files(name: str, fmi_version: int) -> dict[str, bytes]:
    """{name in the FMU's flat sources/: content}: headers, config.h, the .c files."""
    files: dict[str, bytes] = {}
    for header in (*HEADERS, *FMI_HEADERS[fmi_version]):
        files[header] = (NATIVE_DIR / "include" / header).read_bytes()
    files["config.h"] = (NATIVE_DIR / name / "config.h").read_bytes()
    for src in (*MODELS[name].extra_headers, *model_sources(name, fmi_version)):
        folder = NATIVE_DIR / ("src" if (NATIVE_DIR / "src" / src).is_file() else name)
        files[src] = (folder / src).read_bytes()
    return files


@functools.lru_cache(maxsize=None)
def _identity(compiler: tuple[str, ...]) -> str:
    out = subprocess.run(
        [*compiler, "version" if compiler[-1] == "ziglang" else "--version"], capture_output=True, text=True
    )
    return out.stdout.strip().splitlines()[0] if out.stdout.strip() else " ".join(compiler)


def _compiler_identity(compiler: list[str]) -> str:
    """The compiler's version line (part of the cache key)."""
    return _identity(tuple(compiler))


def _cached_binary(
    name: str, platform: Platform | None, compiler: list[str], files: dict[str, bytes], cache: Path
) -> Path:
    """Where the binary of these sources, target and compiler is (or will be) cached."""
    key = hashlib.sha256()
    for fname in sorted(files):
        key.update(fname.encode() + b"\0" + files[fname] + b"\0")
    target = platform.zig_target if platform else "host-cc"
    key.update(
        " ".join(
            [
                *compiler[-1:],
                target,
                *CFLAGS,
                _compiler_identity(compiler),
                *_target_flags(name, platform),
            ]
        ).encode()
    )
    extension = platform.extension if platform else ".so"
    return cache / key.hexdigest()[:32] / f"{name}{extension}"


def _compile(
    name: str,
    fmi_version: int,
    platform: Platform | None,
    compiler: list[str],
    files: dict[str, bytes],
    cache: Path,
) -> Path:
    """Compile one binary (platform None: the system cc for this Linux); returns the cached file."""
    cached = _cached_binary(name, platform, compiler, files, cache)
    if cached.is_file():
        return cached
    target = platform.zig_target if platform else "host-cc"
    extension = platform.extension if platform else ".so"
    with tempfile.TemporaryDirectory(prefix=f"escmrac-native-{name}-") as tmp:
        work = Path(tmp)
        for fname, data in files.items():
            (work / fname).write_bytes(data)
        out = work / "out" / f"{name}{extension}"
        out.parent.mkdir()
        cmd = list(compiler)
        if platform:
            cmd += ["cc", "-target", platform.zig_target]
        cmd += [*CFLAGS, "-shared", "-o", str(out)]
        cmd += [str(work / f) for f in files if f.endswith(".c")]
        cmd += _target_flags(name, platform)
        env = dict(os.environ)
        # zig's own cache (its libc builds per target, minutes when cold) is shared by every binary cache
        env.setdefault("ZIG_GLOBAL_CACHE_DIR", str(_cache_root() / "zig"))
        env.setdefault("ZIG_LOCAL_CACHE_DIR", str(_cache_root() / "zig"))
        result = subprocess.run(cmd, capture_output=True, text=True, cwd=work, env=env)
        if result.returncode != 0 or not out.is_file():
            raise NativeBuildError(
                f"{name} (FMI {fmi_version}, {target}): compilation failed:\n"
                f"{' '.join(cmd)}\n{result.stdout}{result.stderr}"
            )
        write_atomic(cached, lambda tmp: shutil.copyfile(out, tmp))
    return cached


def _target_flags(name: str, platform: Platform | None) -> list[str]:
    """The per-target flags of one binary (part of its cache key, so changing them rebuilds it)."""
    os_name = _os_of(platform)
    flags = {
        "linux": ["-fPIC", "-lm"],
        # the install name (LC_ID_DYLIB) is otherwise the temporary output path of the build
        "darwin": [f"-Wl,-install_name,@rpath/{name}.dylib"],
        "windows": [],
    }[os_name]
    return [*flags, *MODELS[name].link_flags(os_name)]


def _os_of(platform: Platform | None) -> str:
    """ "linux", "windows" or "darwin" (None: the system cc on Linux)."""
    if platform is None or "linux" in platform.zig_target:
        return "linux"
    return "windows" if "windows" in platform.zig_target else "darwin"


def rebuild_command(name: str, os_name: str) -> str:
    """The documented command that rebuilds ``name``'s binary for ``os_name`` from the FMU's sources."""
    return " ".join([REBUILD_COMMANDS[os_name].format(id=name), *MODELS[name].link_flags(os_name)])


def build_description(name: str) -> bytes:
    """FMI 3.0 sources/buildDescription.xml: one BuildConfiguration per platform of :data:`PLATFORMS`
    (an importer links every library of the configuration it picks: Winsock only for Windows)."""
    sources = "\n".join(f'      <SourceFile name="{s}"/>' for s in model_sources(name, 3))
    options = "-O2 -ffp-contract=off -fvisibility=hidden"
    configurations = []
    for platform in PLATFORMS:
        os_name = _os_of(platform)
        libraries = [("m", "libm")] if os_name == "linux" else []
        libraries += [(lib, f"{os_name} system library") for lib in MODELS[name].libraries.get(os_name, ())]
        configurations.append(
            f'  <BuildConfiguration modelIdentifier="{name}" platform="{platform.folder[3]}">\n'
            f'    <SourceFileSet language="C99" compilerOptions="{options}">\n'
            f"{sources}\n    </SourceFileSet>\n"
            + "".join(f'    <Library name="{lib}" description="{text}"/>\n' for lib, text in libraries)
            + "  </BuildConfiguration>\n"
        )
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n<fmiBuildDescription fmiVersion="3.0">\n'
        + "".join(configurations)
        + "</fmiBuildDescription>\n"
    ).encode()


def _readme(name: str) -> bytes:
    lines = [
        f"{name}: native escmrac FMU. Rebuild the binary from this FMU alone (in its unzipped folder):",
        "",
    ]
    lines += [f"  {os_name}: {rebuild_command(name, os_name)}" for os_name in REBUILD_COMMANDS]
    lines += ["", "and put it under binaries/<platform>/. See docs/fmus.md of escmrac.", ""]
    return "\n".join(lines).encode()


def _check_generated(names) -> None:
    for rel, data in generated_files(names).items():
        path = NATIVE_DIR / rel
        if not path.is_file() or path.read_bytes() != data:
            raise NativeBuildError(
                f"fmus/native/{rel} is stale: run python -m escmrac.fmus.toolchain.native_codegen"
            )


def _say(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def build_native_fmus(
    output_dir: str | os.PathLike,
    names=None,
    jobs: int | None = None,
    cache_dir: str | os.PathLike | None = None,
    progress=_say,
) -> dict[tuple[str, int], Path]:
    """Write ``output_dir/native/fmi2/<Name>.fmu`` and ``output_dir/native/fmi3/<Name>.fmu``.

    Returns {(name, FMI version): path}. With zig every platform of :data:`PLATFORMS` is built,
    without it only Linux (system cc; a warning is printed to stderr). Binaries not in the cache
    are compiled ``jobs`` at a time (default: one per core), and ``progress`` (default: a line on
    stderr) is told of each as it is done: ``escmrac: native binary 3/49 done (Plant, FMI 2.0,
    x86_64-windows-gnu)``.
    """
    jobs = jobs or os.cpu_count() or 1
    names = list(MODELS) if names is None else list(names)
    unknown = [n for n in names if n not in MODELS]
    if unknown:
        raise ValueError(f"unknown native FMU(s) {unknown}; known: {', '.join(MODELS)}")
    _check_generated(names)
    cache = Path(cache_dir) if cache_dir else _cache_root()
    zig = zig_command()
    if zig:
        compiler, platforms = zig, list(PLATFORMS)
    else:
        cc = compilers.system_cc()
        if cc is None or not sys.platform.startswith("linux"):
            raise NativeBuildError("no compiler: pip install ziglang (or install cc on Linux)")
        print(
            "escmrac: ziglang not installed: native FMUs get a Linux binary only (system cc)", file=sys.stderr
        )
        compiler, platforms = [cc], [None]
    jobs_list = []
    for name in names:
        for version in (2, 3):
            files = source_files(name, version)
            for platform in platforms:
                if platform is not None and version not in platform.folder:
                    continue
                jobs_list.append((name, version, platform, files))
    uncached = [not _cached_binary(n, pf, compiler, f, cache).is_file() for n, _, pf, f in jobs_list]
    to_compile = sum(uncached)
    if to_compile:  # a cold cache takes minutes (zig builds its C libraries per target first): say so
        progress(
            f"escmrac: compiling {to_compile} native FMU binaries "
            f"({len(names)} FMU{'' if len(names) == 1 else 's'}, FMI 2.0 and 3.0, "
            f"{len(platforms)} platform(s)) into {cache}, {min(jobs, to_compile)} at a time; the first "
            "build takes a few minutes, later ones reuse them"
        )
    binaries: list[Path | None] = [None] * len(jobs_list)
    done = 0
    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        futures = {
            pool.submit(_compile, name, version, platform, compiler, files, cache): i
            for i, (name, version, platform, files) in enumerate(jobs_list)
        }
        for future in as_completed(futures):
            i = futures[future]
            binaries[i] = future.result()
            if uncached[i]:
                done += 1
                name, version, platform, _ = jobs_list[i]
                target = platform.zig_target if platform else "host cc"
                what = f"{name}, FMI {version}.0, {target}"
                progress(f"escmrac: native binary {done}/{to_compile} done ({what})")
    per_fmu: dict[tuple[str, int], list[tuple[Path, str]]] = {}
    for (name, version, platform, _), binary in zip(jobs_list, binaries):
        folder = platform.folder[version] if platform else {2: "linux64", 3: "x86_64-linux"}[version]
        per_fmu.setdefault((name, version), []).append((binary, f"binaries/{folder}/{binary.name}"))
    out: dict[tuple[str, int], Path] = {}
    for (name, version), entries in per_fmu.items():
        dest = Path(output_dir) / "native" / f"fmi{version}" / f"{name}.fmu"
        xml = (NATIVE_DIR / name / f"FMI{version}.xml").read_bytes()
        files = source_files(name, version)

        def write(tmp: Path, xml=xml, files=files, entries=entries, name=name, version=version) -> None:
            with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
                zf.writestr("modelDescription.xml", xml)
                for binary, arc in entries:
                    zf.write(binary, arc)
                for fname, data in files.items():
                    zf.writestr(f"sources/{fname}", data)
                if version == 3:
                    zf.writestr("sources/buildDescription.xml", build_description(name))
                zf.writestr("documentation/README.txt", _readme(name))

        write_atomic(dest, write)
        out[(name, version)] = dest
    return out


if __name__ == "__main__":  # pragma: no cover
    target = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("build") / "fmus"
    for (name, version), path in build_native_fmus(target).items():
        print(f"{name} (FMI {version}): {path}")
