"""Where numba caches the compiled per-tick kernels: a folder keyed by the source they
were compiled from, so that a stale compiled layout is never loaded.

numba's on-disk cache checks a compiled function against its own source file only. The
kernels of systems/ also bake in module-level int constants of other files (the field
indices of systems/math/layout.py) and inline or call compiled functions of other
modules; editing those leaves the cached kernels of the other files valid to numba, and
they would run with the old constants. So numba's cache is pointed (numba.config.CACHE_DIR)
at a folder named by a key over every file the kernels can depend on: any edit of one of
them gives a new, empty folder, and everything is compiled afresh from the current source.
Nothing needs deleting by hand.

The key (sha256, 16 hex characters) covers:
- the content (and relative path) of the *kernel sources*: every `*.py` of systems/math
  and systems/multibody, systems/tick.py, any other `*.py` of the package that mentions
  numba, and, transitively, every module of the package those import statically
  (`import systems.x`, `from systems.x import y`, relative imports; inside functions too;
  read from the text, so a docstring line that reads like an import can only add a file)
  together with the package `__init__.py` files on the way. Constants and helpers reach a
  compiled function only through its module's globals, that is through such imports, so
  this set holds everything a kernel can bake in, also for a kernel added later in a new
  module. It is not simply all of systems/**: editing a Drake LeafSystem (which calls the
  kernels but is not compiled) should not cost the ~30 s recompilation of every kernel.
  Not covered: constants computed from data files or from modules reached by importlib;
  compiled code here does neither.
- the versions of Python, numba and numpy.
`kernel_sources(package_dir)` lists the files, `compute_key(package_dir)` gives the key.

Where: `<base>/<checkout>/<key>/`, where <base> is $NUMBA_CACHE_DIR if the user set it,
else `numba` in the project's cache folder (the one of diagrams/world/model_files.py:
$OBJECT_IMPEDANCE_CACHE, else $XDG_CACHE_HOME/object-impedance, default
~/.cache/object-impedance), and
<checkout> is the package folder's parent name plus a hash of its absolute path (each
checkout or installed copy prunes only its own folders). If <base> is not writable, the
same layout under the temporary directory is used. numba adds its own subfolders (one per
source folder) inside. The process also exports NUMBA_CACHE_DIR=<that folder> (and two
OBJECT_IMPEDANCE_NUMBA_* variables that say it did): numba re-reads its configuration from
the environment on a compilation when a NUMBA_* variable changed, and must find the folder
there, not the old value, for a kernel module imported after that; a child process that
imports the package recognises the inherited value and uses the same base.

This must run before any `njit(cache=True)` function of the package is defined: numba
picks a function's cache locator when the decorator runs (numba/core/caching.py,
`_CacheImpl.__init__` -> `UserProvidedCacheLocator`, which reads numba.config.CACHE_DIR).
systems/__init__.py imports this module first, and every kernel module is inside the
package, so that order holds for any import of anything in systems.

Pruning: on import, a process takes a shared flock on `<key>/in-use.lock` for its whole
life and refreshes the file's time. Then, of the key folders of this checkout, the three
last used are kept; each older one is deleted only if an exclusive non-blocking flock on
its lock file succeeds, i.e. no live process holds it (a process that imports meanwhile
notices that its lock file was deleted and starts again). Without fcntl (Windows) nothing
is pruned.

The key is computed when the package is first imported; a kernel module imported later
in the same process reads its file then. If a kernel source is edited in between, that
module's kernels hold the new content in the old key's folder. So at exit a process
recomputes the key and, if it differs, deletes its folder as well (unless another process
holds it); only a process killed without running atexit handlers escapes this.
"""

from __future__ import annotations

import atexit
import glob
import hashlib
import os
import pathlib
import platform
import re
import shutil
import sys
import tempfile
import warnings

import numba
import numpy

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None

# Bump to change every key (a change of what the key covers).
_KEY_FORMAT = "object-impedance kernel cache 1"
# Key folders of one checkout kept by pruning (the last used, this process's counted), besides
# any another process holds.
KEEP = 3
_LOCK_NAME = "in-use.lock"
# Set by this module in os.environ: the base it chose and the folder it exported as
# NUMBA_CACHE_DIR (so that a child process recognises an inherited NUMBA_CACHE_DIR as ours).
_ENV_BASE = "OBJECT_IMPEDANCE_NUMBA_CACHE_BASE"
_ENV_DIR = "OBJECT_IMPEDANCE_NUMBA_CACHE_DIR"

PACKAGE_DIR = pathlib.Path(__file__).resolve().parent
_PACKAGE = PACKAGE_DIR.name  # "systems"


# --- the key ---------------------------------------------------------------------------

def _module_file(package_dir: pathlib.Path, module: str):
    """The source file of module `systems.a.b` inside package_dir, or None."""
    parts = module.split(".")
    if parts[0] != _PACKAGE:
        return None
    base = package_dir.joinpath(*parts[1:])
    for candidate in (base / "__init__.py", base.with_suffix(".py") if parts[1:] else None):
        if candidate is not None and candidate.is_file():
            return candidate
    return None


def _module_name(package_dir: pathlib.Path, path: pathlib.Path) -> str:
    rel = path.relative_to(package_dir).with_suffix("")
    parts = [_PACKAGE, *rel.parts]
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


# Import statements, read with regular expressions (ast.parse of the ~20 files would cost
# ~80 ms on every import of the package). They may over-match (text in a docstring that
# reads like an import, an alias taken for a module name): that only adds files that exist
# to the key, never leaves one out.
_FROM = re.compile(r"(?:^|;)[ \t]*from[ \t]+(\.*[\w.]*)[ \t]+import[ \t]+(\([^)]*\)|[^\n;]*)",
                   re.M)
_IMPORT = re.compile(r"(?:^|;)[ \t]*import[ \t]+([^\n;]*)", re.M)
_COMMENT = re.compile(r"#[^\n]*")


def _imported_modules(package_dir: pathlib.Path, path: pathlib.Path):
    """Every module of the package that `path` may import (at top level or inside a
    function), with its parent packages, whose __init__ runs on the way."""
    this = _module_name(package_dir, path).split(".")
    anchor_package = this if path.name == "__init__.py" else this[:-1]
    text = path.read_text(encoding="utf-8", errors="replace").replace("\\\n", " ")
    text = _COMMENT.sub("", text)
    names = []
    for m in _FROM.finditer(text):
        module = m.group(1)
        dots = len(module) - len(module.lstrip("."))
        if dots:
            anchor = anchor_package[:len(anchor_package) - (dots - 1)]
            rest = module[dots:]
            module = ".".join(anchor + ([rest] if rest else []))
        names.append(module)
        names += [f"{module}.{n}" for n in re.findall(r"\w+", m.group(2))]
    for m in _IMPORT.finditer(text):
        names += re.findall(r"[\w.]+", m.group(1))
    modules = set()
    for name in names:
        parts = name.split(".")
        if parts[0] == _PACKAGE:
            modules.update(".".join(parts[:i]) for i in range(1, len(parts) + 1))
    return modules


def kernel_sources(package_dir=PACKAGE_DIR) -> list:
    """The files the key covers (see the module docstring), sorted."""
    package_dir = pathlib.Path(package_dir)
    seeds = set((package_dir / "tick.py",) if (package_dir / "tick.py").is_file() else ())
    for sub in ("math", "multibody"):
        seeds.update((package_dir / sub).rglob("*.py"))
    for path in package_dir.rglob("*.py"):
        if "numba" in path.read_text(encoding="utf-8", errors="replace"):
            seeds.add(path)
    seen, todo = set(), list(seeds)
    while todo:
        path = todo.pop()
        if path in seen:
            continue
        seen.add(path)
        # The packages containing this file run their __init__ when it is imported.
        parent = path.parent
        while parent != package_dir.parent and (parent / "__init__.py").is_file():
            todo.append(parent / "__init__.py")
            parent = parent.parent
        for module in _imported_modules(package_dir, path):
            found = _module_file(package_dir, module)
            if found is not None:
                todo.append(found)
    return sorted(seen)


def compute_key(package_dir=PACKAGE_DIR) -> str:
    """sha256 (16 hex characters) of the kernel sources' relative paths and contents and
    of the Python, numba and numpy versions."""
    package_dir = pathlib.Path(package_dir)
    h = hashlib.sha256()
    for part in (_KEY_FORMAT, sys.implementation.name, platform.python_version(),
                 numba.__version__, numpy.__version__):
        h.update(part.encode() + b"\0")
    for path in kernel_sources(package_dir):
        h.update(path.relative_to(package_dir).as_posix().encode() + b"\0")
        h.update(hashlib.sha256(path.read_bytes()).digest())
    return h.hexdigest()[:16]


# --- the folder ------------------------------------------------------------------------

def _user_base() -> pathlib.Path:
    """$NUMBA_CACHE_DIR (or numba.config.CACHE_DIR) if the user set it, not this module in
    a parent process or earlier in this one; else the user cache folder."""
    chosen = os.environ.get("NUMBA_CACHE_DIR") or numba.config.CACHE_DIR or ""
    if chosen and chosen == os.environ.get(_ENV_DIR) and os.environ.get(_ENV_BASE):
        return pathlib.Path(os.environ[_ENV_BASE])
    if chosen:
        return pathlib.Path(os.path.abspath(chosen))
    if os.environ.get("OBJECT_IMPEDANCE_CACHE"):  # the project's cache (model_files.py)
        return pathlib.Path(os.environ["OBJECT_IMPEDANCE_CACHE"]).expanduser() / "numba"
    xdg = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return pathlib.Path(xdg).expanduser() / "object-impedance" / "numba"


def _checkout_name(package_dir: pathlib.Path) -> str:
    tag = hashlib.sha1(str(package_dir).encode()).hexdigest()[:10]
    return f"{package_dir.parent.name or 'root'}-{tag}"


def _writable(folder: pathlib.Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
        return True
    except OSError:
        return False


def _lock(folder: pathlib.Path):
    """Open folder/in-use.lock and hold a shared flock on it (None without fcntl). Retries
    when a pruner deleted the folder between the open and the lock."""
    for _ in range(10):
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / _LOCK_NAME
        f = open(path, "a+b")
        os.utime(path)  # last use, for pruning
        if fcntl is None:
            return f
        fcntl.flock(f.fileno(), fcntl.LOCK_SH)
        try:
            same = os.stat(path).st_ino == os.fstat(f.fileno()).st_ino
        except FileNotFoundError:
            same = False
        if same:
            return f
        f.close()
    raise OSError(f"could not lock the numba cache folder {folder}")


def _last_use(folder: pathlib.Path) -> float:
    try:
        return (folder / _LOCK_NAME).stat().st_mtime
    except OSError:
        try:
            return folder.stat().st_mtime
        except OSError:
            return 0.0


def _delete_if_unused(folder: pathlib.Path) -> bool:
    """Delete folder if an exclusive non-blocking flock on its lock file succeeds (no
    process holds it). Whether it was deleted."""
    if fcntl is None:
        return False
    try:
        f = open(folder / _LOCK_NAME, "a+b")
    except OSError:
        return False
    try:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        shutil.rmtree(folder)
        return True
    except OSError:  # in use, or not deletable
        return False
    finally:
        f.close()


def prune(checkout_dir: pathlib.Path, keep_dir: pathlib.Path, keep: int = KEEP) -> list:
    """Delete the key folders of checkout_dir beyond the `keep` last used (keep_dir
    counted, never deleted) that no process holds. The deleted folders."""
    try:
        folders = [p for p in checkout_dir.iterdir() if p.is_dir() and p != keep_dir]
    except OSError:
        return []
    folders.sort(key=_last_use, reverse=True)
    return [f for f in folders[max(keep - 1, 0):] if _delete_if_unused(f)]


def _at_exit():
    """Release this process's lock; if the kernel sources changed since the key was
    computed, also delete the folder (when no other process holds it): a kernel module
    imported after such an edit was compiled from the new content into the old key's
    folder, which a later process with the old content (an edit undone) would load."""
    global _LOCK_FILE
    try:
        changed = compute_key(PACKAGE_DIR) != KEY
    except OSError:
        changed = True
    if _LOCK_FILE is not None:
        _LOCK_FILE.close()
        _LOCK_FILE = None
    if changed:
        _delete_if_unused(_CACHE_DIR)


def _install():
    key = compute_key(PACKAGE_DIR)
    checkout = _checkout_name(PACKAGE_DIR)
    base = _user_base()
    user = os.getuid() if hasattr(os, "getuid") else "user"
    fallback = pathlib.Path(tempfile.gettempdir()) / f"object-impedance-numba-{user}"
    for candidate in (base, fallback):
        folder = candidate / checkout / key
        if _writable(folder):
            break
    else:
        raise RuntimeError(f"no writable folder for numba's cache (tried {base} and "
                           f"{fallback}); set NUMBA_CACHE_DIR to a writable folder")
    if candidate != base:
        warnings.warn(f"numba cache base {base} is not writable; using {candidate}",
                      stacklevel=3)
    try:
        lock = _lock(folder)
    except OSError:  # no flock on this file system: use the folder, prune nothing
        lock = None
    numba.config.CACHE_DIR = str(folder)
    os.environ["NUMBA_CACHE_DIR"] = str(folder)
    os.environ[_ENV_DIR] = str(folder)
    os.environ[_ENV_BASE] = str(candidate)
    # numba re-reads its configuration from the environment on a compilation when a NUMBA_*
    # variable changed since the last read, which would also undo settings a program made
    # in numba.config by hand: record this one as already read.
    reloader = getattr(numba.core.config, "_env_reloader", None)
    if isinstance(getattr(reloader, "old_environ", None), dict):
        reloader.old_environ["NUMBA_CACHE_DIR"] = str(folder)
    if lock is not None:
        prune(folder.parent, folder)
    return key, folder, lock


KEY, _CACHE_DIR, _LOCK_FILE = _install()
atexit.register(_at_exit)


def cache_dir() -> pathlib.Path:
    """The keyed folder numba caches this package's kernels in, in this process."""
    return _CACHE_DIR


def kernel_is_cached(qualified_name: str) -> bool:
    """True if cache_dir() holds numba's index of the compiled function `qualified_name`,
    module file stem and qualified name, e.g. "tick.controller_tick" or
    "impedance.impedance_control" (compiled once from the current source; the next
    first call loads it instead of compiling)."""
    pattern = f"{glob.escape(qualified_name)}-*.nbi"
    return any(_CACHE_DIR.glob(f"**/{pattern}"))
