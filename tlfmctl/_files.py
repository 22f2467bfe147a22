"""Files the toolbox writes: whole or not at all."""

from __future__ import annotations

import contextlib
import os
import secrets
from pathlib import Path


def write_text(path, text, *, encoding="utf-8", overwrite=True):
    """Write `text` to `path` atomically: into a new file beside it, then renamed over
    it, so that an error or a kill part-way leaves the old file (or none), never part of
    the new one. Without `overwrite` an existing file is a FileExistsError naming it.

    Returns
    -------
    pathlib.Path

    Examples
    --------
    >>> import tempfile
    >>> p = write_text(Path(tempfile.mkdtemp()) / "a.txt", "x\\n")
    >>> p.read_text(), sorted(q.name for q in p.parent.iterdir())
    ('x\\n', ['a.txt'])
    """
    path = Path(path)
    if not overwrite and path.exists():
        raise FileExistsError(f"{str(path)!r} exists: pass overwrite=True to replace it")
    temporary = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        with open(temporary, "x", encoding=encoding, newline="") as fh:
            fh.write(text)
        os.replace(temporary, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(temporary)
        raise
    return path
