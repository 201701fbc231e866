"""systems/kernel_precompile.py: the declared argument types are those the controller
calls each kernel with (a stale declaration would make the first run's second process
compile the wrong specialisation), the child process compiles into the same cache folder
and says which kernels it saved, and a child that dies is reported, the caller going on."""

import dataclasses
import glob
import os
import subprocess
import sys

import pytest

from diagrams.apps.run import simulate
from diagrams.scenario import load_scenario
from systems import kernel_cache, kernel_precompile
from systems.kernel_precompile import FIRST_TICK, KERNELS, SUMMARY

ROOT = str(kernel_cache.PACKAGE_DIR.parent)


@pytest.fixture(scope="module")
def called_kernels():
    """Short runs of both stacks in this process (two hands: the summary's internal-wrench
    kernel runs too): every kernel of KERNELS is then called from Python at least once."""
    base = load_scenario("paper_position_only")
    for stack in ("modular", "fused"):
        result = simulate(dataclasses.replace(base, controller_stack=stack), duration_s=0.01,
                          progress=False)
        assert not result.summary["diverged"], result.summary.get("reason")
    return {name: kernel_precompile.kernel(name) for name in KERNELS}


@pytest.mark.parametrize("name", sorted(KERNELS))
def test_declared_types_are_the_controllers_call(called_kernels, name):
    """The declared signature is one the run compiled or loaded: numba lists a kernel's
    signatures as the argument types it was called with (from Python, or from another
    kernel, as the fused tick calls the law)."""
    assert KERNELS[name] in called_kernels[name].signatures, (
        f"{name} was called with {called_kernels[name].signatures}, declared "
        f"{KERNELS[name]}: update systems/kernel_precompile.py KERNELS")


def test_stacks_lists_are_declared():
    for names in list(FIRST_TICK.values()) + [SUMMARY]:
        for name in names:
            assert name in KERNELS


def _child(args, cache_base, timeout=300):
    env = dict(os.environ, OBJECT_IMPEDANCE_CACHE=str(cache_base))
    for var in ("NUMBA_CACHE_DIR", "OBJECT_IMPEDANCE_NUMBA_CACHE_BASE",
                "OBJECT_IMPEDANCE_NUMBA_CACHE_DIR"):
        env.pop(var, None)  # a fresh cache base, not this process's folder
    return subprocess.run([sys.executable, "-m", "systems.kernel_precompile", *args],
                          capture_output=True, text=True, env=env, cwd=ROOT,
                          timeout=timeout)


def test_child_compiles_into_the_cache_and_names_what_it_saved(tmp_path):
    name = "systems.math.squeeze:squeeze_command"
    done = _child([name], tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == [name]
    assert glob.glob(str(tmp_path / "**" / "squeeze.squeeze_command-*.nbi"), recursive=True)
    # The folder is the one a process of this checkout with that base uses (the key).
    assert glob.glob(str(tmp_path / "**" / kernel_cache.KEY / "**" / "*.nbi"),
                     recursive=True)


def test_unknown_kernel_is_refused_in_one_line(tmp_path):
    done = _child(["systems.math.squeeze:no_such_kernel"], tmp_path, timeout=120)
    assert done.returncode == 2
    assert done.stderr.strip().count("\n") == 0
    assert "no_such_kernel" in done.stderr and "expected one of" in done.stderr
    with pytest.raises(KeyError, match="no_such_kernel"):
        kernel_precompile.BackgroundCompile(["no_such_kernel"])


def test_unknown_stack_and_bad_process_count_are_refused(monkeypatch):
    with pytest.raises(KeyError, match="'nope'.*expected one of"):
        kernel_precompile.start("nope")
    monkeypatch.setenv(kernel_precompile.PROCESSES_ENV, "3")
    with pytest.raises(ValueError, match=r"OBJECT_IMPEDANCE_COMPILE_PROCESSES='3'.*"
                                         r"expected 1 .* or 2"):
        kernel_precompile.start("modular")


def test_one_process_asked_for_starts_no_child(monkeypatch):
    monkeypatch.setenv(kernel_precompile.PROCESSES_ENV, "1")
    assert kernel_precompile.start("modular") is None
    assert kernel_precompile.wait_for_first_tick("modular")  # nothing to wait for


def test_a_child_that_dies_is_reported_and_the_caller_goes_on(capsys):
    child = kernel_precompile.BackgroundCompile(["systems.math.squeeze:squeeze_command"])
    child.stop()
    assert child.wait_for(["systems.math.squeeze:squeeze_command"]) is False
    assert not child.close()
    err = capsys.readouterr().err
    assert err.count("did not finish") == 1 and "compiling them in this process" in err
