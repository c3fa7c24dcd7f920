"""Files the toolkit writes itself, written so that a crash never leaves half of one.

`replacing(path)` yields a temporary file beside `path` (the same folder, so that the rename stays
on one file system); when the block ends without an exception the temporary file is flushed to the
disk and renamed over `path` in one step (os.replace: atomic on POSIX), and on an exception it is
removed and `path` is left as it was. A reader therefore sees the old file or the new one, never a
part, whenever the writer is killed. Writers that want a file name (pandas' to_csv and to_parquet,
matplotlib's savefig, which reads the format from the suffix) write to the yielded path, which keeps
the target's suffix. The standard library has the parts (tempfile, os.replace, os.fsync) but not
the whole, and the package that had it (atomicwrites) is no longer maintained.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

__all__ = ["replacing", "save_figure", "write_text"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


#: Permissions of a file the toolkit writes: those open() would give (mkstemp's own are 0600).
FILE_MODE = 0o666 & ~_umask()


@contextmanager
def replacing(path: Path | str) -> Iterator[Path]:
    """A temporary path to write `path`'s new content to; it replaces `path` when the block succeeds."""
    path = Path(path)
    handle, name = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(handle)
    temporary = Path(name)
    try:
        yield temporary
        with open(temporary, "rb") as written:
            os.fsync(written.fileno())
        os.chmod(temporary, FILE_MODE)
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def write_text(path: Path | str, text: str) -> Path:
    """Write `text` to `path` atomically (see `replacing`); returns the path."""
    with replacing(path) as temporary:
        temporary.write_text(text, encoding="utf-8")
    return Path(path)


def save_figure(fig: Any, path: Path | str, dpi: int = 130) -> Path:
    """matplotlib's fig.savefig(path, dpi), atomically (see `replacing`); returns the path."""
    with replacing(path) as temporary:
        fig.savefig(temporary, dpi=dpi)
    return Path(path)
