"""A preallocated time-series log with named columns, one row per control tick."""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path

import numpy as np

__all__ = ["RunLog"]


class RunLog:
    """Rows of float64 in a preallocated ``(capacity, n)`` array.

    Parameters
    ----------
    columns : sequence of str
        Column names (units in the names: ``t_s``, ``u_px``, ``tau1`` [N·m] ...).
    capacity : int
        Maximum number of rows.
    """

    def __init__(self, columns: Sequence[str], capacity: int):
        if len(set(columns)) != len(columns):
            dup = sorted({c for c in columns if list(columns).count(c) > 1})
            raise ValueError(f"duplicate log columns: {dup}")
        self.columns = tuple(columns)
        self._index = {c: i for i, c in enumerate(self.columns)}
        self._data = np.full((capacity, len(self.columns)), np.nan)
        self.n_rows = 0

    def append(self, row: Sequence[float]) -> None:
        self._data[self.n_rows, :] = row
        self.n_rows += 1

    @property
    def data(self) -> np.ndarray:
        """The ``(T, n)`` rows written so far (a view)."""
        return self._data[: self.n_rows]

    def __getitem__(self, column: str) -> np.ndarray:
        """One column of the rows written so far."""
        return self._data[: self.n_rows, self._index[column]]

    def __contains__(self, column: str) -> bool:
        return column in self._index

    def to_csv(self, path: str | Path) -> None:
        """Write ``log.csv``: a header of column names, then one row per tick (%.10g)."""
        with Path(path).open("w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(self.columns)
            for row in self.data:
                writer.writerow([format(v, ".10g") for v in row])

    def to_npz(self, path: str | Path) -> None:
        np.savez_compressed(path, columns=np.array(self.columns), data=self.data)

    @classmethod
    def from_csv(cls, path: str | Path) -> RunLog:
        """Read a ``log.csv`` back."""
        with Path(path).open(newline="") as fh:
            reader = csv.reader(fh)
            columns = next(reader)
            rows = [[float(v) for v in r] for r in reader]
        log = cls(columns, max(len(rows), 1))
        for r in rows:
            log.append(r)
        return log
