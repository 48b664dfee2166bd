"""Result files: :func:`write_results` writes ``<stem>.csv`` (header
``time,<component>.<variable>,...``), ``<stem>.npz`` and ``<stem>.json`` (run metadata: SSP,
parameter set, versions, wall time) atomically (temporary file + rename). A failed or
interrupted run is written as ``<stem>.partial.*`` with status and error in its metadata, so
nothing incomplete is presented as a complete result. :func:`read_csv` reads them back.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import re

import numpy as np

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


def _remove_dead_writers_leftovers(folder: str) -> None:
    """Temporary files of result writers that were killed (their process is gone)."""
    for name in os.listdir(folder):
        m = re.fullmatch(r"\..+\.(\d+)\.[^.]+\.tmp", name)
        if not m or int(m.group(1)) == os.getpid():
            continue
        try:
            os.kill(int(m.group(1)), 0)
        except ProcessLookupError:
            _unlink(os.path.join(folder, name))
        except OSError:
            pass


def csv_text(time: np.ndarray, values: dict[str, np.ndarray]) -> str:
    """CSV with header ``time,<component>.<variable>,...`` and repr-exact floats."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    names = list(values)
    w.writerow(["time", *names])
    cols = [np.asarray(time, dtype=float)] + [np.asarray(values[n], dtype=float) for n in names]
    for row in zip(*[c.tolist() for c in cols]):
        w.writerow([repr(x) for x in row])
    return buf.getvalue()


def write_results(result, folder: str, stem: str = "results") -> dict[str, str]:
    """Write ``<stem>.csv``, ``.npz`` and ``.json`` into ``folder`` (created) as one set.

    A result that is not complete is written as ``<stem>.partial.*`` instead; any stale complete
    result of the same stem is left untouched. The three files are written to temporary files
    first; then the old ``<stem>.json`` is removed, the data files renamed into place, and the
    new JSON, which records the SHA-256 of both data files, renamed last. A reader
    (:func:`result_set_status`) so tells a complete set from one a kill interrupted: no JSON, or
    data files whose digests differ from the JSON's. Temporary files of killed writers are
    removed by the next write into the folder. Returns {"csv": path, "npz": path, "json": path}.
    """
    os.makedirs(folder, exist_ok=True)
    _remove_dead_writers_leftovers(folder)
    if result.metadata.get("status") != "completed":
        stem = stem + ".partial"
    paths = {ext: os.path.join(folder, f"{stem}.{ext}") for ext in ("csv", "npz", "json")}
    text = csv_text(result.time, result.values)

    def npz(tmp):
        with open(tmp, "wb") as f:  # a file, not a name: np.savez would append ".npz" to the name
            np.savez(f, time=result.time, **{k: v for k, v in result.values.items()})

    temps = {}
    try:
        temps["csv"] = temporary(paths["csv"], lambda tmp: tmp.write_bytes(text.encode("utf-8")))
        temps["npz"] = temporary(paths["npz"], npz)
        meta = dict(result.metadata)
        meta["files"] = {k: os.path.basename(p) for k, p in paths.items() if k != "json"}
        meta["sha256"] = {k: _sha256(temps[k]) for k in ("csv", "npz")}
        meta["samples"] = int(len(result.time))
        data = json.dumps(meta, indent=2, sort_keys=True).encode() + b"\n"
        temps["json"] = temporary(paths["json"], lambda tmp: tmp.write_bytes(data))
        _unlink(paths["json"])  # from here until the last rename the set reads as incomplete
        for ext in ("csv", "npz", "json"):
            os.replace(temps.pop(ext), paths[ext])
    finally:
        for tmp in temps.values():
            _unlink(tmp)
    return paths


def result_set_status(folder: str, stem: str = "results") -> str:
    """ "complete" when ``<stem>.json`` exists and both data files match the digests it records,
    "missing" when none of the three files exists, else "incomplete" (a writer was killed)."""
    paths = {ext: os.path.join(folder, f"{stem}.{ext}") for ext in ("csv", "npz", "json")}
    if not any(os.path.exists(p) for p in paths.values()):
        return "missing"
    try:
        with open(paths["json"], "rb") as f:
            digests = json.load(f)["sha256"]
        if all(_sha256(paths[ext]) == digests[ext] for ext in ("csv", "npz")):
            return "complete"
    except (OSError, ValueError, KeyError, TypeError):
        pass
    return "incomplete"


def read_csv(path: str) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Read a results CSV written by :func:`write_results` (or any ``time,...`` CSV)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows or rows[0][:1] != ["time"]:
        raise ValueError(f"{path}: expected a header starting with 'time'")
    data = np.array([[float(x) for x in r] for r in rows[1:]]).reshape(-1, len(rows[0]))
    return data[:, 0], {name: data[:, i + 1] for i, name in enumerate(rows[0][1:])}


__all__ = ["write_results", "read_csv", "csv_text", "result_set_status", "atomic_write_text", "write_atomic"]
