"""Result recorder: CSV written as the run goes, MATLAB ``.mat`` file at the end.

CSV (docs/design.md section 8): header ``time,<instance>.<variable>,...``, one row per
communication point, every value written with ``repr(float)`` (shortest text that reads
back to the same double).  The file is flushed every ``flush_every`` rows (default: every
row) and on close, so a failure or Ctrl-C keeps everything computed up to the last
communication point.

MAT (:func:`scipy.io.savemat`): one column vector per CSV column, named MATLAB-safe
(``plant.Y`` -> ``plant_Y``, see :func:`matlab_name`), plus ``time``; with ``units``, also a
struct ``units`` (one field per column variable: its unit, ``''`` if none is declared; in MATLAB
``units.plant_Y``) and a struct ``columns`` (the CSV column name of each variable).  Written by
:meth:`Recorder.close`, which the master calls in ``finally`` (also after a failure).
The CSV's units are in the sidecar ``<name>.units.csv`` (:mod:`orchestrator.provenance`).
"""
from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import IO

import numpy as np
from numpy.typing import NDArray

__all__ = ["Recorder", "matlab_name", "matlab_names", "read_csv"]

_MATLAB_MAX = 63


def matlab_name(column: str) -> str:
    """A MATLAB variable name for a column: non-alphanumerics -> ``_``, starts with a letter,
    at most 63 characters (``plant.Y`` -> ``plant_Y``)."""
    name = re.sub(r"[^A-Za-z0-9_]", "_", column)
    if not name or not name[0].isalpha():
        name = "v_" + name
    return name[:_MATLAB_MAX]


def matlab_names(columns: Sequence[str]) -> list[str]:
    """:func:`matlab_name` of every column, made unique with ``_2``, ``_3``, ... suffixes."""
    out: list[str] = []
    used: set[str] = set()
    for col in columns:
        base = matlab_name(col)
        name, i = base, 2
        while name in used:
            suffix = f"_{i}"
            name = base[:_MATLAB_MAX - len(suffix)] + suffix
            i += 1
        used.add(name)
        out.append(name)
    return out


class Recorder:
    """Collects one row per communication point; writes CSV (optional) and MAT (optional).

    Parameters
    ----------
    columns : sequence of str
        Column names *after* ``time`` (``instance.variable``).
    csv_path, mat_path : Path, optional
        Output files (``None``: not written; the data is still kept in memory).
    capacity : int
        Expected number of rows.  Only a first chunk of at most :attr:`CHUNK_ROWS` rows is
        allocated; the recording grows by chunks of that size as rows arrive, so memory is
        proportional to what has been recorded (a stop time of hours does not allocate the
        whole run up front).
    flush_every : int
        Flush the CSV every this many rows (1: every row).
    units : sequence of str, optional
        Unit of every column, ``time`` first (``""``: none); stored in the MAT file.

    Notes
    -----
    Use as a context manager or call :meth:`close` in ``finally``.
    """

    def __init__(self, columns: Sequence[str], csv_path: Path | None = None,
                 mat_path: Path | None = None, *, capacity: int = 1024,
                 flush_every: int = 1, units: Sequence[str] | None = None) -> None:
        self.columns: list[str] = ["time", *columns]
        if len(set(self.columns)) != len(self.columns):
            raise ValueError("duplicate column names")
        if units is not None and len(units) != len(self.columns):
            raise ValueError(f"{len(units)} units for {len(self.columns)} columns (time included)")
        self.units: list[str] | None = None if units is None else [str(u) for u in units]
        self.csv_path = Path(csv_path) if csv_path is not None else None
        self.mat_path = Path(mat_path) if mat_path is not None else None
        self.flush_every = max(1, int(flush_every))
        first = min(max(1, int(capacity)), self.CHUNK_ROWS)
        self._chunks: list[NDArray[np.float64]] = [np.empty((first, len(self.columns)))]
        self._used = 0                  # rows used in the last chunk
        self._n = 0
        self._file: IO[str] | None = None
        self._closed = False
        if self.csv_path is not None:
            self.csv_path.parent.mkdir(parents=True, exist_ok=True)
            self._file = self.csv_path.open("w", encoding="utf-8", newline="")
            self._file.write(",".join(self.columns) + "\n")
            self._file.flush()

    # ------------------------------------------------------------------ writing
    #: Rows per chunk of the recording (65 536 rows of 20 columns: 10 MiB).
    CHUNK_ROWS = 65536

    @property
    def n_rows(self) -> int:
        """Rows recorded so far."""
        return self._n

    @property
    def allocated_bytes(self) -> int:
        """Bytes of the buffers holding the recording (at most one chunk more than used)."""
        return sum(c.nbytes for c in self._chunks)

    def _rows(self) -> NDArray[np.float64]:
        """The rows recorded so far as one array (the chunks joined: a copy unless one chunk)."""
        last = self._chunks[-1][: self._used]
        if len(self._chunks) == 1:
            return last
        return np.concatenate(self._chunks[:-1] + [last])

    def record(self, time: float, values: NDArray[np.float64] | Sequence[float]) -> None:
        """Append the row ``(time, *values)``."""
        if self._closed:
            raise RuntimeError("recorder is closed")
        chunk = self._chunks[-1]
        if self._used == chunk.shape[0]:
            if chunk.shape[0] < self.CHUNK_ROWS:     # a small first chunk: double it
                chunk = np.concatenate([chunk, np.empty_like(chunk)])[: self.CHUNK_ROWS]
                self._chunks[-1] = chunk
            else:
                chunk = np.empty((self.CHUNK_ROWS, len(self.columns)))
                self._chunks.append(chunk)
                self._used = 0
        row = chunk[self._used]
        row[0] = time
        row[1:] = values
        self._used += 1
        self._n += 1
        if self._file is not None:
            self._file.write(",".join(map(repr, row.tolist())) + "\n")
            if self._n % self.flush_every == 0:
                self._file.flush()

    def close(self) -> None:
        """Flush and close the CSV, write the MAT file (idempotent)."""
        if self._closed:
            return
        self._closed = True
        try:
            if self._file is not None:
                self._file.flush()
                self._file.close()
        finally:
            if self.mat_path is not None:
                self._write_mat(self.mat_path)

    def _write_mat(self, path: Path) -> None:
        from scipy.io import savemat

        path.parent.mkdir(parents=True, exist_ok=True)
        data = self._rows()
        names = matlab_names(self.columns)
        content: dict[str, object] = {name: np.ascontiguousarray(data[:, j])
                                      for j, name in enumerate(names)}
        if self.units is not None and not {"units", "columns"} & set(names):
            content["units"] = dict(zip(names, self.units, strict=True))
            content["columns"] = dict(zip(names, self.columns, strict=True))
        savemat(str(path), content, oned_as="column", do_compression=True)

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # ------------------------------------------------------------------ reading
    def as_dict(self) -> dict[str, NDArray[np.float64]]:
        """``{column name: 1-D array}`` of the rows recorded so far (copies)."""
        data = self._rows()
        return {name: data[:, j].copy() for j, name in enumerate(self.columns)}


def read_csv(path: Path | str) -> dict[str, NDArray[np.float64]]:
    """Read a result CSV written by :class:`Recorder` into ``{column: array}``."""
    path = Path(path)
    with path.open(encoding="utf-8") as f:
        header = f.readline().rstrip("\n").split(",")
        rows = [line.rstrip("\n").split(",") for line in f if line.strip()]
    arr = np.array([[float(x) for x in r] for r in rows], dtype=float).reshape(len(rows), len(header))
    return {name: arr[:, j].copy() for j, name in enumerate(header)}
