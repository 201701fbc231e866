"""Writing results so that a reader sees the old file or the whole new one, never a part."""

import contextlib
import os
import pathlib
import tempfile


@contextlib.contextmanager
def atomic_path(path):
    """Yields a temporary path beside `path` (same suffix); on success it replaces `path`,
    on failure it is removed."""
    path = pathlib.Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
    os.close(fd)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        pathlib.Path(tmp).unlink(missing_ok=True)
        raise


def write_text_atomic(path, text: str):
    """Writes `text` to `path` so that a reader sees the old file or the new one."""
    with atomic_path(path) as tmp:
        pathlib.Path(tmp).write_text(text)
