"""The expected failures of cfdem_collapse: one base class, CollapseError, and one subclass per stage.

Each error also subclasses the standard exception it stands for (a bad value
is a ValueError, a missing file a FileNotFoundError, a solver that failed a
RuntimeError), so callers that catch the standard ones keep working, and it
carries its context as attributes (`field`, `value`, `limit`, `path`, ...)
besides the message. The command line catches CollapseError in one place
(cli.CollapseGroup) and prints it as one line, exit status 2; anything else is
a bug and keeps its traceback.
"""

from __future__ import annotations

import re
from pathlib import Path

__all__ = [
    "AnalysisError",
    "CaseExistsError",
    "CfdCaseError",
    "CollapseError",
    "DumpFormatError",
    "FluidOutputError",
    "LockError",
    "MissingFileError",
    "OutputExistsError",
    "RunError",
    "SceneError",
    "StudyError",
    "toml_syntax_error",
]


class CollapseError(Exception):
    """Base of every expected failure: the message says what is wrong and what to do."""

    def __init__(self, message: str, *, path: Path | str | None = None) -> None:
        super().__init__(message)
        self.path = Path(path) if path is not None else None


class SceneError(CollapseError, ValueError):
    """An invalid scene: the field, its value and the limit (or the file and the place in it)."""

    def __init__(
        self,
        message: str,
        *,
        field: str | None = None,
        value: object = None,
        limit: str | None = None,
        path: Path | str | None = None,
        line: int | None = None,
        column: int | None = None,
    ) -> None:
        super().__init__(message, path=path)
        self.field, self.value, self.limit = field, value, limit
        self.line, self.column = line, column


_TOML_PLACE = re.compile(r"\(at line (\d+), column (\d+)\)")


def toml_syntax_error(path: Path, error: ValueError) -> SceneError:
    """A SceneError for a file tomllib refused, with the line and column from tomllib's message."""
    place = _TOML_PLACE.search(str(error))
    line, column = (int(place.group(1)), int(place.group(2))) if place else (None, None)
    where = f"line {line}, column {column}" if place else "somewhere"
    message = _TOML_PLACE.sub("", str(error)).strip()
    return SceneError(f"{path}: not valid TOML at {where}: {message}", path=path, line=line, column=column)


class MissingFileError(CollapseError, FileNotFoundError):
    """A file or folder the command needs is not there (a scene file, a case folder, a run's dumps)."""


class OutputExistsError(CollapseError, FileExistsError):
    """A command would overwrite a file that is already there (a figure, a study folder's file)."""


class CaseExistsError(OutputExistsError):
    """Rendering would overwrite a file with different content (a rendered case is immutable)."""


class CfdCaseError(CollapseError, ValueError):
    """A scene that cannot be turned into a cfdemSolverPiso case (message says why)."""


class RunError(CollapseError, RuntimeError):
    """A run that cannot start or did not finish; the message says why and what to do.

    `log` is the log of the command that failed, `tail` its last lines.
    """

    def __init__(self, message: str, *, path: Path | str | None = None, log: Path | None = None, tail: str = ""):
        super().__init__(message, path=path)
        self.log, self.tail = log, tail


class LockError(RunError):
    """The case is being run by another process (`host`, `pid`), or its lock cannot be read."""

    def __init__(self, message: str, *, path: Path, host: str | None = None, pid: int | None = None) -> None:
        super().__init__(message, path=path)
        self.host, self.pid = host, pid


class DumpFormatError(CollapseError, ValueError):
    """A dump file that does not follow LIGGGHTS' `dump custom` layout."""


class FluidOutputError(CollapseError, ValueError):
    """CFD output (OpenFOAM time directories, foamToVTK) that cannot be read as the scene's fluid."""


class AnalysisError(CollapseError, ValueError):
    """A case whose output cannot be analysed (no frames, no particles)."""


class StudyError(CollapseError, ValueError):
    """An invalid study spec or study folder; the message names the key, the value and what is expected."""
