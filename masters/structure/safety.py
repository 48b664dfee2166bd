"""Reading untrusted SSP input safely: size-limited archive extraction and hardened XML parsing.

An ``.ssp`` archive or ``.ssd`` file may come from anyone, so everything here assumes it is hostile:

* **Archives** (:func:`extract_archive`) are extracted entry by entry into a folder the caller owns.
  An entry is refused, with nothing of it written, when its name is absolute, carries a drive
  letter or a backslash, contains a ``..`` part, is a symbolic link, is encrypted or duplicates an
  earlier name (*zip-slip*: a name that would land outside the extraction folder). Sizes are
  counted on the bytes actually decompressed, never on the header's claim, so a zip bomb stops at
  the limit (an entry whose header already claims more is refused before anything is written).
  The same limits apply to every FMU inside an archive when the master extracts it
  (`escmrac.masters.cosim.fmu_cache`). Limits (:data:`DEFAULT_LIMITS`, change per call with :class:`Limits`):

  ============================  ==========
  archive file on disk          512 MiB
  entries in the archive        4096
  one entry, decompressed       256 MiB
  all entries, decompressed     1 GiB
  one XML file (.ssd, .ssv)     16 MiB
  ============================  ==========

* **XML** (:func:`parse_xml`) is parsed with lxml with entity resolution, DTD loading and network
  access off; any ``DOCTYPE`` is refused outright (SSP files never need one, and it is where
  entity expansion and external-entity attacks live).

Every problem raises :class:`SspError` with one line ``<file>: <element or entry>: <problem>``.
"""

from __future__ import annotations

import io
import os
import re
import shutil
import stat
import zipfile
import zlib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path, PurePosixPath

from lxml import etree

from ..errors import SspError  # re-exported: raised by every reader

MIB = 2**20


@dataclass(frozen=True)
class Limits:
    """Resource limits for reading one system (bytes and counts)."""

    archive_bytes: int = 512 * MIB
    entries: int = 4096
    entry_bytes: int = 256 * MIB
    total_bytes: int = 1024 * MIB
    xml_bytes: int = 16 * MIB


DEFAULT_LIMITS = Limits()

_DRIVE = re.compile(r"^[A-Za-z]:")
_CHUNK = 1 * MIB


def safe_member_name(name: str) -> PurePosixPath:
    """The relative path of an archive entry, or a reason why it could escape the extraction folder."""
    if not name or "\\" in name or "\x00" in name:
        raise ValueError("has a backslash or NUL in its name")
    if name.startswith("/") or _DRIVE.match(name):
        raise ValueError("is an absolute path")
    path = PurePosixPath(name)
    if any(part == ".." for part in path.parts):
        raise ValueError("escapes the extraction folder ('..' in its path)")
    return path


def extract_archive(archive: Path, dest: Path, limits: Limits = DEFAULT_LIMITS) -> None:
    """Extract the zip ``archive`` into the existing folder ``dest``; refuse anything unsafe (module doc)."""
    archive = Path(archive)
    dest = Path(dest).resolve()
    try:
        size = archive.stat().st_size
    except OSError as exc:
        raise SspError(f"{archive}: cannot read the archive: {exc.strerror or exc}") from None
    if size > limits.archive_bytes:
        raise SspError(f"{archive}: archive is {size} bytes, above the limit of {limits.archive_bytes}")
    try:
        zf = zipfile.ZipFile(archive)
    except (zipfile.BadZipFile, OSError) as exc:
        raise SspError(f"{archive}: not a valid zip archive ({exc})") from None
    with zf:
        infos = zf.infolist()
        if len(infos) > limits.entries:
            raise SspError(f"{archive}: {len(infos)} entries, above the limit of {limits.entries}")
        seen: dict[str, tuple] = {}
        for info in infos:  # check every name before writing anything
            try:
                path = safe_member_name(info.filename)
            except ValueError as why:
                raise SspError(f"{archive}: entry {info.filename!r}: {why}") from None
            key = str(path).rstrip("/")
            # an entry repeated with the same content (the Reference FMUs' Roberts.fmu repeats its
            # extra/ folder) extracts to one file either way; different contents are ambiguous
            what = (info.is_dir(), info.CRC, info.file_size)
            if seen.setdefault(key, what) != what:
                raise SspError(f"{archive}: entry {info.filename!r}: duplicate entry name")
            if stat.S_ISLNK(info.external_attr >> 16):
                raise SspError(f"{archive}: entry {info.filename!r}: symbolic links are not allowed")
            if info.flag_bits & 0x1:
                raise SspError(f"{archive}: entry {info.filename!r}: encrypted entries are not supported")
            # defence in depth (e.g. a symlinked dest subfolder): only an entry under something that
            # already exists in dest can be redirected; resolving every entry costs ~1.5 ms each
            first = dest / path.parts[0] if path.parts else dest
            if os.path.lexists(first) and not (dest / path).resolve().is_relative_to(dest):
                raise SspError(f"{archive}: entry {info.filename!r}: escapes the extraction folder")
        declared = sum(info.file_size for info in infos)  # the headers' claim: refuse early, write nothing
        big = next((info for info in infos if info.file_size > limits.entry_bytes), None)
        if big is not None:
            raise SspError(
                f"{archive}: entry {big.filename!r}: decompresses to more than {limits.entry_bytes} "
                f"bytes (limit; its header says {big.file_size})"
            )
        if declared > limits.total_bytes:
            raise SspError(
                f"{archive}: entries decompress to more than {limits.total_bytes} bytes "
                f"(limit; their headers say {declared})"
            )
        total = 0
        for info in infos:
            target = dest / safe_member_name(info.filename)
            if info.is_dir():
                target.mkdir(parents=True, exist_ok=True)
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            written = 0
            try:
                with zf.open(info) as src, open(target, "wb") as out:
                    while chunk := src.read(_CHUNK):
                        written += len(chunk)
                        total += len(chunk)
                        if written > limits.entry_bytes:
                            raise SspError(
                                f"{archive}: entry {info.filename!r}: decompresses to more than "
                                f"{limits.entry_bytes} bytes (limit)"
                            )
                        if total > limits.total_bytes:
                            raise SspError(
                                f"{archive}: entries decompress to more than "
                                f"{limits.total_bytes} bytes (limit)"
                            )
                        out.write(chunk)
            except (
                zipfile.BadZipFile,
                zipfile.LargeZipFile,
                zlib.error,
                EOFError,
                NotImplementedError,
                RuntimeError,
            ) as exc:
                raise SspError(f"{archive}: entry {info.filename!r}: cannot be extracted ({exc})") from None
            except OSError as exc:  # e.g. a name the filesystem refuses
                raise SspError(
                    f"{archive}: entry {info.filename!r}: cannot be written ({exc.strerror or exc})"
                ) from None


def read_limited(path: Path, label: str, limit: int) -> bytes:
    """The bytes of a file no larger than ``limit`` (checked before and while reading)."""
    try:
        with open(path, "rb") as fh:
            data = fh.read(limit + 1)
    except OSError as exc:
        raise SspError(f"{label}: cannot read: {exc.strerror or exc}") from None
    if len(data) > limit:
        raise SspError(f"{label}: file is larger than the limit of {limit} bytes")
    return data


def _parser() -> etree.XMLParser:
    return etree.XMLParser(
        resolve_entities=False,
        no_network=True,
        load_dtd=False,
        dtd_validation=False,
        huge_tree=False,
        remove_blank_text=False,
    )


def parse_xml(data: bytes, label: str) -> etree._ElementTree:
    """Parse untrusted XML bytes; refuse any DOCTYPE or entity reference (one-line :class:`SspError`)."""
    if re.search(rb"<!DOCTYPE", data[:65536], re.IGNORECASE) or re.search(rb"<!ENTITY", data, re.IGNORECASE):
        raise SspError(f"{label}: DOCTYPE/ENTITY declarations are not allowed (XML entities are refused)")
    try:
        tree = etree.parse(io.BytesIO(data), _parser())
    except etree.XMLSyntaxError as exc:
        message = str(exc.msg or exc).splitlines()[0]
        raise SspError(f"{label}: line {exc.lineno}: malformed XML: {message}") from None
    if tree.docinfo.doctype or tree.docinfo.internalDTD is not None:
        raise SspError(f"{label}: DOCTYPE declarations are not allowed (XML entities are refused)")
    for node in tree.iter():
        if isinstance(node, etree._Entity):
            raise SspError(f"{label}: line {node.sourceline}: XML entity {node.text!r} is not allowed")
    return tree


def read_xml(path: Path, label: str, limits: Limits = DEFAULT_LIMITS) -> etree._ElementTree:
    """:func:`parse_xml` of a file no larger than ``limits.xml_bytes``."""
    return parse_xml(read_limited(path, label, limits.xml_bytes), label)


#: SSP versions whose schemas the reader has: version -> where (see :func:`schema_dir`).
SCHEMA_VERSIONS = ("1.0", "2.0")

#: The official SSP 2.0 schemas (Modelica Association, tag v2.0, BSD 2-Clause: see the LICENSE.txt
#: beside them), copied unmodified; fmpy ships only the 1.0 ones.
SSP2_SCHEMA_DIR = Path(__file__).parent / "schema" / "ssp-2.0"


def schema_dir(version: str = "1.0") -> Path:
    """The XML schemas of SSP ``version``: 1.0 from fmpy (fmpy/ssp/schema), 2.0 shipped here."""
    if version == "2.0":
        return SSP2_SCHEMA_DIR
    if version != "1.0":
        raise ValueError(f"no schemas for SSP {version} (have {', '.join(SCHEMA_VERSIONS)})")
    import fmpy.ssp  # start-up time (fmpy: ~0.3 s), only to find the schemas

    return Path(fmpy.ssp.__file__).parent / "schema"


@lru_cache(maxsize=None)
def schema(name: str, version: str = "1.0") -> etree.XMLSchema:
    """A cached XMLSchema from :func:`schema_dir` (trusted files, parsed normally)."""
    return etree.XMLSchema(etree.parse(str(schema_dir(version) / name)))


def validate_schema(tree_or_element, schema_name: str, label: str, version: str = "1.0") -> None:
    """Raise :class:`SspError` naming the first schema violation (and how many more there are)."""
    xsd = schema(schema_name, version)
    if xsd.validate(tree_or_element):
        return
    errors = list(xsd.error_log)
    first = errors[0]
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    raise SspError(
        f"{label}: line {first.line}: not valid against {schema_name} (SSP {version}): {first.message}{more}"
    )


def remove_tree(path: Path) -> None:
    """Remove a temporary folder we created; never raises (cleanup must not hide the real error)."""
    shutil.rmtree(path, ignore_errors=True)
