"""Result files: :func:`write_results` writes ``<stem>.npz`` (the default format: NumPy's
uncompressed archive, one float64 array a column, ``time`` and ``<component>.<variable>``; 2 M
samples of 31 columns in well under 2 s, benchmarks/result_files.py), on request ``<stem>.csv``
(header ``time,<component>.<variable>,...``, repr-exact floats: slow for long runs), and
``<stem>.json`` (run metadata: SSP, parameter set, versions, wall time, ``units`` of every column)
atomically (temporary file + rename). A failed or interrupted run is written as
``<stem>.partial.*`` with status and error in its metadata, so nothing incomplete is presented as
a complete result. A folder holds one result set: a complete write removes the stale files of
earlier runs of the same stem (partials, a format not written this time) and killed writers'
temporary files, and says which. :func:`read_results` and :func:`read_csv` read them back.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import re

import zipfile

import numpy as np
from numpy.lib import format as npformat

# the one atomic-write helper (escmrac.fmus.atomic); atomic_write_text and write_atomic re-exported
from ...fmus.atomic import atomic_write_text, temporary, write_atomic


def _unlink(path: str) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


def _sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(1 << 20):
            h.update(chunk)
    return h.hexdigest()


def _digest(path, kind: str) -> str:
    """What the JSON records of a data file, to tell it from another run's: an NPZ's members' CRC-32s
    (from its zip directory: every byte was summed as it was written, none is read again, so a
    500 MB archive costs nothing here), a CSV's SHA-256."""
    if kind == "npz":
        with zipfile.ZipFile(path) as z:
            return "zip-crc32:" + ",".join(f"{i.filename}={i.CRC:08x}/{i.file_size}" for i in z.infolist())
    return "sha256:" + _sha256(path)


def write_npz(path, time, values) -> None:
    """``np.savez`` (uncompressed; ``np.load`` reads it) written a column at a time straight from the
    arrays' memory: no copies, about a third faster than np.savez for large runs."""
    with open(path, "wb") as f, zipfile.ZipFile(f, "w", zipfile.ZIP_STORED, allowZip64=True) as z:
        for name, column in {"time": time, **values}.items():
            a = np.ascontiguousarray(column, dtype=_column_dtype(column))
            with z.open(f"{name}.npy", "w", force_zip64=True) as member:
                npformat.write_array_header_1_0(member, npformat.header_data_from_array_1_0(a))
                member.write(memoryview(a).cast("B"))


#: The formats write_results writes by default, and all it can write.
DEFAULT_FORMATS = ("npz",)
FORMATS = ("npz", "csv")


def _remove_dead_writers_leftovers(folder: str) -> list[str]:
    """Temporary files of result writers that were killed (their process is gone); their names."""
    removed = []
    for name in os.listdir(folder):
        m = re.fullmatch(r"\..+\.(\d+)\.[^.]+\.tmp", name)
        if not m or int(m.group(1)) == os.getpid():
            continue
        try:
            os.kill(int(m.group(1)), 0)
        except ProcessLookupError:
            _unlink(os.path.join(folder, name))
            removed.append(name)
        except OSError:
            pass
    return removed


def _remove_stale(folder: str, stem: str, keep) -> list[str]:
    """``<stem>.{npz,csv,json}`` and ``<stem>.partial.*`` of earlier runs not in ``keep``."""
    removed = []
    for name in sorted(os.listdir(folder)):
        for base in (stem, stem + ".partial"):
            if name in keep or not name.startswith(base + "."):
                continue
            if name[len(base) + 1 :] in (*FORMATS, "json"):
                _unlink(os.path.join(folder, name))
                removed.append(name)
    return removed


def _column_dtype(column) -> type:
    """float for numbers; str for a text column (a String's values, a Binary's hex digits)."""
    return str if np.asarray(column).dtype.kind in "US" else float


def csv_text(time: np.ndarray, values: dict[str, np.ndarray]) -> str:
    """CSV with header ``time,<component>.<variable>,...``, repr-exact floats and text columns
    (String values, Binary values as hex digits) as they are."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    names = list(values)
    w.writerow(["time", *names])
    cols = [np.asarray(time, dtype=float)] + [
        np.asarray(values[n], dtype=_column_dtype(values[n])) for n in names
    ]
    for row in zip(*[c.tolist() for c in cols]):
        w.writerow([x if isinstance(x, str) else repr(x) for x in row])
    return buf.getvalue()


def write_results(
    result, folder: str, stem: str = "results", formats=DEFAULT_FORMATS, units=None, say=None
) -> dict[str, str]:
    """Write ``<stem>.<format>`` for each of ``formats`` ("npz", the default; "csv") and
    ``<stem>.json`` into ``folder`` (created) as one set.

    A result that is not complete is written as ``<stem>.partial.*`` instead; any stale complete
    result of the same stem is left untouched. A complete one removes the stale files of the same
    stem (an earlier run's partials, a format not written this time): a folder holds one result
    set. The files are written to temporary files first; then the old ``<stem>.json`` is removed,
    the data files renamed into place, and the new JSON, which records the SHA-256 of each data
    file and the ``units`` of every column (``units``: column -> unit; time is in s), renamed last.
    A reader (:func:`result_set_status`) so tells a complete set from one a kill interrupted: no
    JSON, or data files whose digests differ from the JSON's. Temporary files of killed writers are
    removed by the next write into the folder. ``say`` (a callable) is told, in one line, what stale
    files were removed. Returns {format: path, ..., "json": path}.
    """
    formats = tuple(dict.fromkeys(formats))
    unknown = [f for f in formats if f not in FORMATS]
    if unknown or not formats:
        raise ValueError(f"result formats must be some of {', '.join(FORMATS)}, got {formats!r}")
    os.makedirs(folder, exist_ok=True)
    removed = _remove_dead_writers_leftovers(folder)
    if result.metadata.get("status") != "completed":
        stem = stem + ".partial"
    paths = {ext: os.path.join(folder, f"{stem}.{ext}") for ext in (*formats, "json")}

    def npz(tmp):
        write_npz(tmp, result.time, result.values)

    def csv_file(tmp):
        tmp.write_bytes(csv_text(result.time, result.values).encode("utf-8"))

    writers = {"npz": npz, "csv": csv_file}
    temps = {}
    try:
        for ext in formats:
            temps[ext] = temporary(paths[ext], writers[ext])
        meta = dict(result.metadata)
        meta["files"] = {k: os.path.basename(p) for k, p in paths.items() if k != "json"}
        meta["digests"] = {k: _digest(temps[k], k) for k in formats}
        meta["samples"] = int(len(result.time))
        meta["units"] = {"time": "s", **{k: (units or {}).get(k) or "" for k in result.values}}
        data = json.dumps(meta, indent=2, sort_keys=True).encode() + b"\n"
        temps["json"] = temporary(paths["json"], lambda tmp: tmp.write_bytes(data))
        _unlink(paths["json"])  # from here until the last rename the set reads as incomplete
        for ext in (*formats, "json"):
            os.replace(temps.pop(ext), paths[ext])
    finally:
        for tmp in temps.values():
            _unlink(tmp)
    # complete: the earlier runs' files of the stem, partials too; partial: an earlier partial's
    # formats not written this time (stem is <stem>.partial: a complete set stays untouched)
    removed += _remove_stale(folder, stem, {os.path.basename(p) for p in paths.values()})
    if removed and say is not None:
        say(f"removed stale result files from {folder}: {', '.join(removed)}")
    return paths


def result_set_status(folder: str, stem: str = "results") -> str:
    """ "complete" when ``<stem>.json`` exists and the data files it names match the digests it
    records, "missing" when no file of the set exists, else "incomplete" (a writer was killed, or a
    data file is another run's)."""
    paths = {ext: os.path.join(folder, f"{stem}.{ext}") for ext in (*FORMATS, "json")}
    if not any(os.path.exists(p) for p in paths.values()):
        return "missing"
    try:
        with open(paths["json"], "rb") as f:
            digests = json.load(f)["digests"]
        if digests and all(_digest(paths[ext], ext) == digests[ext] for ext in digests):
            return "complete"
    except (OSError, ValueError, KeyError, TypeError):
        pass
    return "incomplete"


def read_results(path: str) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(time, {column: array}) of a result file written by :func:`write_results`, either format."""
    if os.fspath(path).endswith(".npz"):
        with np.load(path) as data:
            cols = {k: data[k] for k in data.files}
        return cols.pop("time"), cols
    return read_csv(path)


def read_csv(path: str) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Read a results CSV written by :func:`write_results` (or any ``time,...`` CSV)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows or rows[0][:1] != ["time"]:
        raise ValueError(f"{path}: expected a header starting with 'time'")
    cells = np.array(rows[1:], dtype=str).reshape(-1, len(rows[0]))
    columns = {}
    for i, name in enumerate(rows[0]):
        try:
            columns[name] = cells[:, i].astype(float)
        except ValueError:  # a text column (String, Binary as hex)
            columns[name] = cells[:, i]
    return columns.pop("time"), columns


__all__ = [
    "write_results",
    "read_results",
    "read_csv",
    "DEFAULT_FORMATS",
    "FORMATS",
    "csv_text",
    "result_set_status",
    "atomic_write_text",
    "write_atomic",
]
