"""The first run's compilation on two cores: a second process compiles the kernels of the
controller's first tick while this one builds the diagram.

numba compiles in the process that calls a kernel, one kernel at a time, holding the GIL,
and the machine this targets has two cores. On a cold cache (a fresh clone, an edited
kernel: systems/kernel_cache.py) building the experiment compiles the kinematics and the
grasp estimate's kernels (the initial object pose), and the warm-up tick then compiles the
control law's; serially that is about 60 s. `BackgroundCompile` starts
`python -m systems.kernel_precompile NAME...` which compiles the named kernels of `KERNELS`
from their declared argument types into the same on-disk cache (the child inherits
NUMBA_CACHE_DIR), printing each name when it is saved; the warm-up waits for the names it
needs (`wait_for_first_tick`) and then loads them instead of compiling, and the summary
waits for its kernel the same way (`wait_for`), which the child compiles last. Numbers in docs/performance.md "First run".

The argument types are declared here, once per kernel: numba needs a signature to compile
without a call, and the child builds no diagram to call from (that is the work it runs
beside). A declared signature that no longer matches the controller's call (an argument
added or its type changed) costs time, never correctness: the caller's own signature is
compiled in the caller as without this module. tests/test_kernel_precompile.py fails on
such a mismatch, by comparing each kernel's compiled signatures after real runs with these.
"""

from __future__ import annotations

import atexit
import importlib
import os
import subprocess
import sys
import tempfile

from numba.core import types as nt

from systems import kernel_cache


def _array(dtype, ndim, readonly=False):
    return nt.Array(dtype, ndim, "C", readonly=readonly)


# Argument type shorthands: F float64, I int64, B bool; the digit is the array's
# dimension; R a read-only array (pydrake hands out some inputs and parameters read-only).
F1, F2 = _array(nt.float64, 1), _array(nt.float64, 2)
F1R = _array(nt.float64, 1, readonly=True)
I1, I1R = _array(nt.int64, 1), _array(nt.int64, 1, readonly=True)
B1 = _array(nt.boolean, 1)
f8, i8, b1 = nt.float64, nt.int64, nt.boolean

# "module:function" -> the argument types the controller calls it with.
KERNELS = {
    # The modular stack's first tick: the external wrench (18), the PI (15), the law
    # (20)-(22). (Not the F/T sensor's bushing law: it calls the tree kinematics, which
    # this process compiles while building; the child would compile them a second time.)
    "systems.math.estimation:estimate_external_wrench":
        (F1, I1R, F1, f8, F1R, F1, F1),
    "systems.math.squeeze:squeeze_command":
        (F1, F1, I1R, B1, f8, f8, F1, F1R, F1, I1R),
    "systems.math.impedance:impedance_control":
        (F1, I1R, F1, I1R, B1, i8, F1, F1, F2, F2, F1, F1, F2, F1, F2, F2, F2, F2, F2,
         F2, F2, b1, F1, b1, f8, i8, b1, F1, I1R, b1),
    # The fused stack's one tick.
    "systems.tick:controller_tick":
        (F1, F1, F1, F1, F1, F1, F1, F1, I1R, I1, I1R, F1, I1R),
    # The summary's internal-wrench coordinates (after the simulation).
    "systems.math.squeeze:internal_other_coordinates": (F2, F2, B1, F1),
}

# What each controller stack's warm-up tick needs, in the order the child compiles them,
# then the summary's kernel (which this process needs only after the simulation). Each
# side about 40 s on the reference machine: here building (36 s) and the bushing law (5 s),
# there the law's kernels (34 s) and the summary's (8 s).
FIRST_TICK = {
    "modular": ("systems.math.estimation:estimate_external_wrench",
                "systems.math.squeeze:squeeze_command",
                "systems.math.impedance:impedance_control"),
    "fused": ("systems.tick:controller_tick",),
}
SUMMARY = ("systems.math.squeeze:internal_other_coordinates",)

# 1: compile in the calling process only; 2: in two processes; unset: two where a second
# core is idle (`_two_processes`).
PROCESSES_ENV = "OBJECT_IMPEDANCE_COMPILE_PROCESSES"


def kernel(name: str):
    """The numba dispatcher `name` ("module:function") of KERNELS."""
    module, function = kernel_name_checked(name).split(":")
    return getattr(importlib.import_module(module), function)


def compile_kernel(name: str) -> None:
    """Compiles kernel `name` for its declared argument types (or loads it from the cache)."""
    kernel(name).compile(KERNELS[name])


class BackgroundCompile:
    """A child process compiling `names` (default: all of KERNELS) into this process's
    numba cache folder. `wait_for(names)` blocks until the child has saved them (or ended);
    `close()` waits for the rest."""

    def __init__(self, names=None):
        self.names = tuple(KERNELS if names is None else names)
        for name in self.names:
            kernel_name_checked(name)
        self.done: set = set()
        self.failed = False
        env = dict(os.environ)
        root = str(kernel_cache.PACKAGE_DIR.parent)
        env["PYTHONPATH"] = os.pathsep.join([root] + [p for p in [env.get("PYTHONPATH")] if p])
        # stderr to a file: a pipe nobody reads while waiting on stdout could fill and
        # stall the child (numba's warnings).
        self._stderr = tempfile.TemporaryFile(mode="w+t")
        self._process = subprocess.Popen(
            [sys.executable, "-m", "systems.kernel_precompile", *self.names],
            stdout=subprocess.PIPE, stderr=self._stderr, text=True, env=env, cwd=root)

    def running(self) -> bool:
        """Whether the child is still compiling."""
        return self._process.poll() is None

    def wait_for(self, names) -> bool:
        """Blocks until every one of `names` is compiled by the child; False (and one line
        on stderr, once) if the child ended without them: the caller then compiles them
        itself, as it would without a child."""
        missing = set(names) - self.done
        while missing and not self._process.stdout.closed:
            line = self._process.stdout.readline()
            if not line:
                break
            self.done.add(line.strip())
            missing.discard(line.strip())
        if missing:
            self._report_failure(missing)
        return not missing

    def close(self) -> bool:
        """Waits for the child to end; whether it compiled all its kernels."""
        ok = self.wait_for(self.names)
        self._process.wait()
        self._process.stdout.close()
        self._stderr.close()
        return ok

    def stop(self) -> None:
        """Stops the child (numba writes each cache file whole: a temporary file renamed, so
        a stopped child leaves nothing half-written)."""
        self._process.terminate()
        self._process.wait()

    def _report_failure(self, missing):
        if self.failed:
            return
        self.failed = True
        self._process.wait()
        self._stderr.seek(0)
        err = self._stderr.read().strip()
        last = err.splitlines()[-1] if err else f"exit status {self._process.returncode}"
        print(f"the background compilation of {len(missing)} kernels did not finish "
              f"({last}); compiling them in this process", file=sys.stderr, flush=True)


def kernel_name_checked(name: str) -> str:
    """`name`, if KERNELS declares it; else a KeyError naming the declared ones."""
    if name not in KERNELS:
        raise KeyError(f"unknown kernel {name!r}: expected one of {sorted(KERNELS)}")
    return name


_RUNNING: BackgroundCompile | None = None


def start(controller_stack: str) -> BackgroundCompile | None:
    """Starts the child compiling the first tick's kernels of `controller_stack`
    (FIRST_TICK), then the summary's (SUMMARY). None when compiling in one process is asked for (PROCESSES_ENV=1), or,
    unless PROCESSES_ENV=2 asks for two, when this process may run on one core only or no
    core is idle (the 1-minute load average, this process's included, at least the cores
    less a half), or when a child of
    this process is still running (the caller then compiles what that one does not)."""
    global _RUNNING
    if controller_stack not in FIRST_TICK:
        raise KeyError(f"unknown controller_stack {controller_stack!r}: expected one of "
                       f"{sorted(FIRST_TICK)}")
    if not _two_processes() or (_RUNNING is not None and _RUNNING.running()):
        return None
    if _RUNNING is None:
        atexit.register(_stop)
    else:
        _RUNNING.close()  # ended: its pipe and error file are closed now, not at collection
    _RUNNING = BackgroundCompile(FIRST_TICK[controller_stack] + SUMMARY)
    return _RUNNING


def wait_for_first_tick(controller_stack: str) -> bool:
    """Waits for the child's kernels of `controller_stack`'s first tick (True at once if no
    child was started)."""
    return wait_for(FIRST_TICK[controller_stack])


def _two_processes() -> bool:
    value = os.environ.get(PROCESSES_ENV, "").strip()
    if value:
        if value not in ("1", "2"):
            raise ValueError(f"{PROCESSES_ENV}={value!r}: expected 1 (compile in this "
                             f"process only) or 2 (a second process compiles aside)")
        return value == "2"
    cores = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    count = len(cores) if cores is not None else (os.cpu_count() or 1)
    # Only where a core is idle: on a machine that other work keeps busy the second
    # process competes for the same cores and repeats the kernels both sides call (the
    # linear algebra, SO(3)), and the first run took longer (measured: docs/performance.md
    # "First run"). This process's own work counts about 1 in the load average already.
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else 0.0
    return count >= 2 and load < count - 0.5


def wait_for(names) -> bool:
    """Waits for the child of `start` to compile `names` (True at once if none was
    started)."""
    if _RUNNING is None:
        return True
    return _RUNNING.wait_for([n for n in names if n in _RUNNING.names])


def _stop():
    """At exit, a child still compiling is stopped: this process needs no more of it."""
    if _RUNNING is not None and _RUNNING.running():
        _RUNNING.stop()


def main(argv=None) -> int:
    names = list(sys.argv[1:] if argv is None else argv) or list(KERNELS)
    try:
        for name in names:
            kernel_name_checked(name)
    except KeyError as e:
        print(f"kernel_precompile: {e.args[0]}", file=sys.stderr)
        return 2
    for name in names:
        compile_kernel(name)
        print(name, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
