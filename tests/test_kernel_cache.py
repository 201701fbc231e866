"""systems/kernel_cache.py: numba's cache folder is keyed by every kernel source, so a layout
edit can never leave a kernel compiled with the old field indices in use."""

import fcntl
import json
import os
import pathlib
import re
import shutil
import subprocess
import sys
import textwrap

import numba
import pytest

from systems import kernel_cache

PACKAGE = kernel_cache.PACKAGE_DIR

# The grasp estimate's p_NO (3,) and v_rel (n, 3) swapped: with n = 1 both are 3 numbers, so
# a kernel compiled with the old EST_P reads v_rel where the new layout put it.
P_NO, V_REL = '("p_NO", (3,))', '("v_rel", ("n", 3))'


def _copy_package(root: pathlib.Path) -> pathlib.Path:
    """A copy of systems/ (without its __pycache__) as root/systems."""
    dest = root / "systems"
    shutil.copytree(PACKAGE, dest, ignore=shutil.ignore_patterns("__pycache__"))
    return dest


def _swap_p_and_v_rel(package: pathlib.Path):
    """Swap two fields of GRASP_ESTIMATE in the copy's layout.py, consistently: EST_P
    becomes v_rel's old position and EST_VREL p_NO's. Constants derived by name
    (GRASP_ESTIMATE.indices(...)) follow by themselves; constants written as range(8) are
    swapped too."""
    path = package / "math" / "layout.py"
    text = path.read_text()
    assert text.count(P_NO) == 1 and text.count(V_REL) == 1, "layout.py changed shape"
    text = text.replace(P_NO, "@P@").replace(V_REL, P_NO).replace("@P@", V_REL)
    if "GRASP_ESTIMATE.indices(" not in text:
        line = re.search(r"^EST_R, .*= range\(8\)$", text, re.M)
        assert line, "layout.py changed shape"
        names = line.group(0).replace("EST_P,", "@P@").replace("EST_VREL,", "EST_P,")
        text = text.replace(line.group(0), names.replace("@P@", "EST_VREL,"))
    path.write_text(text)


def test_key_follows_the_kernel_sources_and_nothing_else(tmp_path):
    package = _copy_package(tmp_path)
    key = kernel_cache.compute_key(package)
    assert len(key) == 16 and int(key, 16) >= 0
    # Nothing changed: the same key, for the copy as for the checkout (the key is over
    # contents, not where the files are), and again.
    assert key == kernel_cache.compute_key(PACKAGE)
    assert key == kernel_cache.compute_key(package)

    # A LeafSystem that calls the kernels but is not compiled: not a kernel source.
    leaf = package / "control_stack.py"
    assert leaf not in kernel_cache.kernel_sources(package)
    leaf.write_text(leaf.read_text() + "\n# edited\n")
    assert kernel_cache.compute_key(package) == key

    # One field reordered in layout.py: a new key.
    _swap_p_and_v_rel(package)
    swapped = kernel_cache.compute_key(package)
    assert swapped != key
    # ... and back: the old key again (its folder, if still there, is valid again).
    _swap_p_and_v_rel(package)
    assert kernel_cache.compute_key(package) == key


def test_every_compiled_module_and_what_it_imports_is_a_kernel_source(tmp_path):
    sources = set(kernel_cache.kernel_sources(PACKAGE))
    compiled = {p for p in PACKAGE.rglob("*.py") if "njit" in p.read_text()}
    assert compiled and compiled <= sources
    for name in ("tick.py", "math/layout.py", "math/status.py", "__init__.py",
                 "math/__init__.py", "multibody/__init__.py"):
        assert PACKAGE / name in sources

    # A kernel in a new module outside systems/math and systems/multibody, with its
    # constants in a plain module it imports relatively: both are covered.
    package = _copy_package(tmp_path)
    (package / "consts.py").write_text("SLOT = 1\n")
    (package / "new_kernel.py").write_text(textwrap.dedent("""\
        import numba
        from .consts import (  # the slot (see below)
            SLOT)

        @numba.njit(cache=True)
        def pick(x):
            return x[SLOT]
        """))
    sources = kernel_cache.kernel_sources(package)
    assert package / "new_kernel.py" in sources and package / "consts.py" in sources
    key = kernel_cache.compute_key(package)
    (package / "consts.py").write_text("SLOT = 2\n")
    assert kernel_cache.compute_key(package) != key


def test_the_process_caches_in_the_keyed_folder():
    folder = kernel_cache.cache_dir()
    assert folder.name == kernel_cache.KEY and folder.is_dir()
    assert pathlib.Path(numba.config.CACHE_DIR) == folder
    assert os.environ["NUMBA_CACHE_DIR"] == str(folder)
    assert not kernel_cache.kernel_is_cached("no_such_module.no_such_kernel")


def test_prune_keeps_the_last_used_and_those_in_use(tmp_path):
    checkout = tmp_path / "checkout"
    folders = []
    for i in range(6):  # 0 is the oldest
        folder = checkout / f"key{i}"
        folder.mkdir(parents=True)
        (folder / "in-use.lock").touch()
        os.utime(folder / "in-use.lock", (1000 + i, 1000 + i))
        folders.append(folder)
    current = folders[0]  # the folder of this process: kept however old
    with open(folders[1] / "in-use.lock", "rb") as held:  # another process uses key1
        fcntl.flock(held.fileno(), fcntl.LOCK_SH)
        deleted = kernel_cache.prune(checkout, current, keep=3)
    assert sorted(deleted) == [folders[2], folders[3]]
    assert sorted(p.name for p in checkout.iterdir()) == ["key0", "key1", "key4", "key5"]


PROBE = textwrap.dedent("""\
    import json
    import numpy as np
    import systems
    from systems.math import layout as L
    from systems.math.squeeze import _contact_points

    b = L.GRASP_ESTIMATE.bind(n=1, m=6)
    est = np.zeros(b.size)
    b.view(est, "p_NO")[:] = [1.0, 2.0, 3.0]
    b.view(est, "v_rel")[:] = [[100.0, 200.0, 300.0]]
    out = {"file": systems.__file__, "EST_P": L.EST_P}
    if hasattr(systems, "kernel_cache"):
        out["cache_dir"] = str(systems.kernel_cache.cache_dir())
        out["cached_before"] = systems.kernel_cache.kernel_is_cached("squeeze._contact_points")
    # squeeze._contact_points: p_NO + r_i, p_NO read with layout.EST_P (a constant of
    # layout.py, compiled into the kernel of squeeze.py).
    out["p"] = _contact_points(est, b.offsets, 1).ravel().tolist()
    stats = _contact_points.stats
    out["hits"] = sum(stats.cache_hits.values())
    out["misses"] = sum(stats.cache_misses.values())
    print(json.dumps(out))
    """)


def _run_probe(root: pathlib.Path, numba_cache: pathlib.Path) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("OBJECT_IMPEDANCE_NUMBA")}
    env.update(NUMBA_CACHE_DIR=str(numba_cache), PYTHONPATH=str(root))
    done = subprocess.run([sys.executable, "-c", PROBE], cwd=root, env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert pathlib.Path(out["file"]).resolve().parent == (root / "systems").resolve()
    return out


def test_a_layout_edit_never_runs_the_stale_compiled_kernel(tmp_path):
    """Compile, reuse from the cache, edit layout.py, run again: the new layout, compiled
    afresh in a new folder under the user's NUMBA_CACHE_DIR."""
    root, numba_cache = tmp_path / "src", tmp_path / "numba-cache"
    package = _copy_package(root)

    first = _run_probe(root, numba_cache)
    assert first["p"] == [1.0, 2.0, 3.0]
    assert not first["cached_before"] and first["misses"] == 1
    assert pathlib.Path(first["cache_dir"]).is_relative_to(numba_cache)

    again = _run_probe(root, numba_cache)  # the cache works: loaded, not compiled
    assert again["cache_dir"] == first["cache_dir"] and again["cached_before"]
    assert again["hits"] == 1 and again["misses"] == 0 and again["p"] == first["p"]

    _swap_p_and_v_rel(package)
    after = _run_probe(root, numba_cache)
    assert after["EST_P"] != first["EST_P"]
    assert after["p"] == [1.0, 2.0, 3.0], "the stale kernel read v_rel for p_NO"
    assert after["cache_dir"] != first["cache_dir"]
    assert not after["cached_before"] and after["misses"] == 1


def test_a_folder_whose_sources_changed_while_in_use_is_dropped_at_exit(tmp_path):
    """A kernel module imported after an edit would compile the new content into the old
    key's folder: a process that sees its key's sources changed deletes its folder at exit;
    one that sees them unchanged keeps it."""
    root, numba_cache = tmp_path / "src", tmp_path / "numba-cache"
    package = _copy_package(root)
    program = textwrap.dedent("""\
        import pathlib, sys
        import systems
        print(systems.kernel_cache.cache_dir())
        if sys.argv[1] == "edit":
            layout = pathlib.Path(systems.__file__).parent / "math" / "layout.py"
            layout.write_text(layout.read_text() + "\\n# edited\\n")
        """)
    env = {k: v for k, v in os.environ.items() if not k.startswith("OBJECT_IMPEDANCE_NUMBA")}
    env.update(NUMBA_CACHE_DIR=str(numba_cache), PYTHONPATH=str(root))

    def run(arg):
        done = subprocess.run([sys.executable, "-c", program, arg], cwd=root, env=env,
                              capture_output=True, text=True, timeout=120, check=True)
        return pathlib.Path(done.stdout.strip())

    kept = run("keep")
    assert kept.is_dir() and kept.is_relative_to(numba_cache)
    assert run("edit") == kept and not kept.exists()
    assert "edited" in (package / "math" / "layout.py").read_text()


def test_plain_numba_cache_would_run_the_stale_layout(tmp_path):
    """The premise of the test above, with the package's __init__ emptied (no keyed folder):
    numba reloads squeeze.py's kernel after the layout edit and reads the old slot."""
    root, numba_cache = tmp_path / "src", tmp_path / "numba-cache"
    package = _copy_package(root)
    (package / "__init__.py").write_text("")
    assert _run_probe(root, numba_cache)["p"] == [1.0, 2.0, 3.0]
    _swap_p_and_v_rel(package)
    stale = _run_probe(root, numba_cache)
    assert stale["hits"] == 1
    assert stale["p"] == [100.0, 200.0, 300.0]
