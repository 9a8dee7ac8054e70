"""Strict numeric text-table reading shared by the MOTChallenge and KITTI readers.

Every reader goes through :func:`read_numeric_table`, so every malformed file fails the same
way: a :class:`~mot_jax.errors.DataFormatError` naming the file, the line and what was expected.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from mot_jax.errors import DataFormatError


def read_lines(path: str | os.PathLike) -> list[tuple[int, str]]:
  """Returns the non-blank lines of a text file with their 1-based numbers."""
  path = Path(path)
  if path.is_dir():
    raise DataFormatError(path, None, "expected a file, got a folder")
  if not path.is_file():
    raise DataFormatError(path, None, "file not found" if not path.exists() else
                          "expected a regular file")
  try:
    text = path.read_text()
  except UnicodeDecodeError as e:
    raise DataFormatError(path, None,
                          f"expected a text file (not decodable: {e.reason})") from None
  except OSError as e:
    raise DataFormatError(path, None, f"expected a readable file ({e.strerror})") from None
  return [(i + 1, line) for i, line in enumerate(text.splitlines()) if line.strip()]


def split_fields(line: str, sep: str | None) -> list[str]:
  """Splits on ``sep`` (None: any whitespace), tolerating a trailing separator."""
  fields = [f.strip() for f in (line.split(sep) if sep else line.split())]
  if sep and fields and fields[-1] == "":
    fields = fields[:-1]
  return fields


def read_numeric_table(path: str | os.PathLike, ncols: Iterable[int], *, sep: str | None = ",",
                       what: str = "") -> tuple[np.ndarray, np.ndarray]:
  """Reads a numeric table whose rows all have the same allowed number of columns.

  Args:
    path: the file.
    ncols: the allowed column counts (all rows must agree with the first row).
    sep: field separator; None splits on whitespace.
    what: a short description of the row format, quoted in error messages.

  Returns:
    (values [N, C] float64, line_numbers [N] int64); N may be 0 for an empty file.

  Raises:
    DataFormatError: missing file, wrong column count, non-numeric or non-finite field.
  """
  allowed = tuple(sorted(set(ncols)))
  lines = read_lines(path)
  fast = _parse_fast(lines, sep, allowed)
  if fast is not None:
    return fast
  fmt = f" ({what})" if what else ""
  width = None
  rows, numbers = [], []
  for lineno, line in lines:
    fields = split_fields(line, sep)
    if width is None:
      if len(fields) not in allowed:
        raise DataFormatError(path, lineno, f"expected {_cols(allowed)} columns{fmt}, "
                              f"got {len(fields)}{_separator_hint(line, sep, allowed)}")
      width = len(fields)
    elif len(fields) != width:
      raise DataFormatError(path, lineno, f"expected {width} columns like the first row{fmt}, "
                            f"got {len(fields)}")
    try:
      vals = [float(f) for f in fields]
    except ValueError:
      bad = next(f for f in fields if not _is_float(f))
      raise DataFormatError(path, lineno, f"expected numeric fields{fmt}, got {bad!r}") from None
    if not all(np.isfinite(vals)):
      raise DataFormatError(path, lineno, f"expected finite numbers{fmt}, got NaN or inf")
    rows.append(vals)
    numbers.append(lineno)
  if not rows:
    return np.zeros((0, allowed[0]), np.float64), np.zeros((0,), np.int64)
  return np.asarray(rows, np.float64), np.asarray(numbers, np.int64)


def _parse_fast(lines, sep, allowed):
  """NumPy's C parser on a well-formed table (4-5x the line-by-line reader on MOT17's gt):
  (values, line numbers), or None for anything it rejects or :func:`read_numeric_table`
  would, which then reads the file line by line and names the first bad line."""
  if not lines:
    return None
  try:
    values = np.loadtxt([line for _, line in lines], delimiter=sep, comments=None, ndmin=2,
                        dtype=np.float64)
  except ValueError:  # ragged rows, a non-numeric or empty field (a trailing separator)
    return None
  if values.shape[1] not in allowed or not np.isfinite(values).all():
    return None
  return values, np.fromiter((n for n, _ in lines), np.int64, len(lines))


def check_integer(path, values: np.ndarray, lines: np.ndarray, name: str) -> np.ndarray:
  """Checks that a column holds integers; returns it as int64."""
  bad = np.nonzero(values != np.round(values))[0]
  if bad.size:
    raise DataFormatError(path, int(lines[bad[0]]), f"expected an integer {name}, "
                          f"got {float(values[bad[0]]):g}")
  return values.astype(np.int64)


def check_range(path, values: np.ndarray, lines: np.ndarray, name: str, lo=None, hi=None):
  """Checks lo <= values <= hi row by row, naming the first offending line."""
  bad = np.zeros(values.shape, bool)
  if lo is not None:
    bad |= values < lo
  if hi is not None:
    bad |= values > hi
  idx = np.nonzero(bad)[0]
  if idx.size:
    lo_s = "-inf" if lo is None else f"{lo:g}"
    hi_s = "inf" if hi is None else f"{hi:g}"
    raise DataFormatError(path, int(lines[idx[0]]), f"expected {name} in [{lo_s}, {hi_s}], "
                          f"got {values[idx[0]]:g}")


def check_positive(path, values: np.ndarray, lines: np.ndarray, name: str):
  """Checks values > 0 row by row (box widths and heights)."""
  idx = np.nonzero(~(values > 0))[0]
  if idx.size:
    raise DataFormatError(path, int(lines[idx[0]]), f"expected a positive {name}, "
                          f"got {values[idx[0]]:g}")


def _separator_hint(line: str, sep: str | None, allowed: tuple[int, ...]) -> str:
  """Why a row may have split into the wrong number of fields: another separator."""
  if sep is None:
    return ""
  for other, name in ((None, "spaces or tabs"), (";", "semicolons"), (",", "commas")):
    if other != sep and len(split_fields(line, other)) in allowed:
      return f" (the fields look separated by {name}; expected {sep!r})"
  return ""


def _cols(allowed: tuple[int, ...]) -> str:
  return " or ".join(str(c) for c in allowed)


def _is_float(s: str) -> bool:
  try:
    float(s)
    return True
  except ValueError:
    return False
