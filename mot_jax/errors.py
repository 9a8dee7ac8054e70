"""Errors for bad input, and the one path every command takes to report a failure.

* :class:`DataFormatError` -- a malformed or missing input file (names the file, the line and
  what was expected); :class:`RunError` -- a run that could not finish for a reason outside the
  input (a worker process died, the video encoder failed). Both pickle, so a worker process
  reports exactly the message one process would.
* :func:`run_reported` -- "catch, print one line, exit 2": every entry point (``mot-jax`` and
  the ``experiments/`` scripts) runs its work through it, so a user-facing failure ends in one
  line ``PROG: error: MESSAGE`` and exit code 2, with the traceback only under ``--debug``.
* :func:`warn` -- a :class:`MotJaxWarning`; under :func:`run_reported` it prints as one line
  ``PROG: warning: MESSAGE`` (library users get an ordinary Python warning).
"""

from __future__ import annotations

import contextlib
import os
import sys
import traceback
import warnings
from collections.abc import Callable
from typing import Any

#: Exit code of a user-facing failure (argparse uses the same for usage errors).
EXIT_ERROR = 2
EXIT_INTERRUPTED = 130


class MotJaxError(Exception):
  """Base of the project's own user-facing errors (bad input, bad config, a run that could not
  finish). Only these (and OSError from the file system) are reported as one line by
  :func:`run_reported`; any other exception is a bug and keeps its traceback."""


class InputError(MotJaxError, ValueError):
  """A bad argument or input value (an API call's arrays, a command-line option)."""


class ConfigError(MotJaxError, ValueError):
  """A bad config: unknown key, malformed ``key=value``, a value of the wrong type or out of its
  range, a key the chosen parts do not read, or settings that contradict each other."""


class DataFormatError(MotJaxError, ValueError):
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
    self.line = None if line is None else int(line)
    self.expected = expected
    where = self.path if self.line is None else f"{self.path}:{self.line}"
    super().__init__(f"{where}: {expected}")

  def __reduce__(self):
    # BaseException pickles as cls(*self.args), i.e. with the formatted message only; rebuild
    # from the three fields instead (and keep notes added on the way, see add_note).
    return (type(self), (self.path, self.line, self.expected), self.__dict__)


class RunError(MotJaxError, RuntimeError):
  """A run could not finish for a reason outside the input files (message says what to do)."""


class MotJaxWarning(UserWarning):
  """Something the user should know that does not stop the run (e.g. an empty det.txt)."""


#: What counts as a user-facing failure: the project's own errors (MotJaxError: InputError,
#: ConfigError, DataFormatError, RunError), files and folders (OSError) and a training run that
#: diverged (FloatingPointError). Anything else, a ValueError from inside NumPy or JAX
#: included, is a bug and keeps its traceback.
USER_ERRORS = (MotJaxError, OSError, FloatingPointError)


def warn(message: str) -> None:
  """Issues a :class:`MotJaxWarning` (one line ``PROG: warning: ...`` under run_reported)."""
  warnings.warn(message, MotJaxWarning, stacklevel=2)


def add_note(error: BaseException, note: str) -> BaseException:
  """Adds a note that :func:`message` appends to the error line (PEP 678 ``__notes__``)."""
  notes = getattr(error, "__notes__", None)
  if notes is None:
    notes = []
    error.__notes__ = notes
  notes.append(note)
  return error


def message(error: BaseException) -> str:
  """The one-line text of an error: its message (an OSError as ``FILE: reason``) and notes."""
  if isinstance(error, OSError) and error.strerror and error.filename is not None:
    text = f"{os.fsdecode(error.filename)}: {error.strerror}"
    if error.filename2 is not None:
      text += f" (and {os.fsdecode(error.filename2)})"
  else:
    text = str(error) or type(error).__name__
  parts = [text] + [str(n) for n in getattr(error, "__notes__", ())]
  return "; ".join(" ".join(line.split()) for p in parts for line in p.splitlines()
                   if line.strip())


def _close_progress_bars() -> None:
  """Ends every open tqdm bar on its own line, so that what is printed next is not glued on."""
  tqdm = sys.modules.get("tqdm")
  if tqdm is None:
    return
  for bar in list(getattr(tqdm.tqdm, "_instances", ())):
    with contextlib.suppress(Exception):
      bar.close()


def print_line(text: str) -> None:
  """Prints one line to stderr on a line of its own, above any progress bar that is running."""
  tqdm = sys.modules.get("tqdm")
  if tqdm is not None and getattr(tqdm.tqdm, "_instances", None):
    tqdm.tqdm.write(text, file=sys.stderr)
  else:
    print(text, file=sys.stderr, flush=True)


@contextlib.contextmanager
def one_line_warnings(prog: str):
  """Within the block, a MotJaxWarning prints as ``PROG: warning: MESSAGE`` (no source line)."""
  shown = warnings.showwarning

  def show(msg, category, filename, lineno, file=None, line=None):
    if issubclass(category, MotJaxWarning):
      print_line(f"{prog}: warning: {message(msg) if isinstance(msg, BaseException) else msg}")
    else:
      shown(msg, category, filename, lineno, file, line)

  with warnings.catch_warnings():  # restores showwarning and the filters on exit
    warnings.simplefilter("default", MotJaxWarning)
    warnings.showwarning = show
    yield


def run_reported(prog: str, fn: Callable[[], Any], *, debug: bool = False) -> int:
  """Runs ``fn()`` and turns a user-facing failure into one line on stderr and exit code 2.

  Args:
    prog: the name the line starts with, e.g. ``"mot-jax track"`` or ``"train_2d.py"``.
    fn: the work; its return value is ignored.
    debug: print the traceback too (``--debug``).

  Returns:
    0 on success, 2 (:data:`EXIT_ERROR`) after a user-facing failure (:data:`USER_ERRORS`),
    130 after Ctrl-C. Other exceptions (bugs) propagate with their traceback.
  """
  try:
    with one_line_warnings(prog):
      fn()
  except BrokenPipeError:
    # The reader of stdout went away (`mot-jax config show | head`): not an error to report.
    with contextlib.suppress(OSError):
      os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 1
  except USER_ERRORS as e:
    _close_progress_bars()
    if debug:
      traceback.print_exc()
    print(f"{prog}: error: {message(e)}", file=sys.stderr, flush=True)
    return EXIT_ERROR
  except KeyboardInterrupt:
    _close_progress_bars()
    if debug:
      traceback.print_exc()
    print(f"{prog}: interrupted", file=sys.stderr, flush=True)
    return EXIT_INTERRUPTED
  except BaseException:
    _close_progress_bars()
    raise
  return 0
