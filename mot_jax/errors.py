"""The one error type for malformed input files."""

from __future__ import annotations

import os


class DataFormatError(ValueError):
  """A data file is missing or malformed.

  The message always names the file, the line (1-based, when the problem is on a line) and
  what was expected, e.g. ``det/det.txt:12: expected 7 or 10 columns, got 6``.

  Attributes:
    path: the offending file.
    line: 1-based line number, or None for whole-file problems (missing file, empty video).
    expected: what the reader expected to find.
  """

  def __init__(self, path: str | os.PathLike, line: int | None, expected: str):
    self.path = os.fspath(path)
    self.line = line
    self.expected = expected
    where = self.path if line is None else f"{self.path}:{line}"
    super().__init__(f"{where}: {expected}")
