"""Writing results so that a reader sees the old file or the whole new one, never a part."""

import contextlib
import os
import pathlib
import shutil
import tempfile


def current_umask() -> int:
    """The process's umask, read without changing it where Linux allows (/proc), else by
    setting and restoring it."""
    try:
        for line in pathlib.Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path):
    """Yields a temporary path beside `path` (same suffix, the mode a plain open() would
    give: 0666 minus the umask); on success it replaces `path`, on failure it is removed."""
    path = pathlib.Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
    try:
        # mkstemp creates the file 0600; give it the mode open() would (0666 & ~umask).
        os.fchmod(fd, 0o666 & ~current_umask())
    finally:
        os.close(fd)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        pathlib.Path(tmp).unlink(missing_ok=True)
        raise


def replace_between(text: str, begin: str, end: str, body: str, where: str = "the page") -> str:
    """`text` with what lies between its marker lines `begin` and `end` replaced by `body`
    (the generated part of a hand-written page: begin, a blank line, body, end). A page
    without exactly one of each is refused: ValueError naming `where`."""
    if text.count(begin) != 1 or text.count(end) != 1:
        raise ValueError(f"{where}: expected one {begin!r} and one {end!r} marker line")
    head, rest = text.split(begin)
    _, tail = rest.split(end)
    return f"{head}{begin}\n\n{body}\n{end}{tail}"


def write_text_atomic(path, text: str):
    """Writes `text` to `path` so that a reader sees the old file or the new one."""
    with atomic_path(path) as tmp:
        pathlib.Path(tmp).write_text(text)


@contextlib.contextmanager
def atomic_folder(out_dir):
    """A temporary folder beside `out_dir` to write a run folder into; renamed to
    `out_dir` (replacing an older one) when the block ends, removed if it raises, so an
    interrupted run leaves nothing that looks complete. Its mode is what mkdir gives."""
    out_dir = pathlib.Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = pathlib.Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.partial-", dir=out_dir.parent))
    try:
        yield tmp
        tmp.chmod(0o777 & ~current_umask())  # mkdtemp makes it 0700; as mkdir would
        if out_dir.exists():
            old = out_dir.with_name(f".{out_dir.name}.old-{os.getpid()}")
            out_dir.rename(old)
            tmp.rename(out_dir)
            shutil.rmtree(old, ignore_errors=True)
        else:
            tmp.rename(out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise

