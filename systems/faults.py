"""Non-finite signals are caught in Python before Drake sees them.

Drake's own checks (e.g. MultibodyPlant::SetPositionsAndVelocities on a NaN) end the process,
so every system that hands a signal to Drake, and the controller's inputs and output, check
it first and raise NonFiniteSignal naming the signal and the time. The Simulator passes the
exception up to the caller, which saves the logs so far and reports the divergence.
"""

import math

import numpy as np


def _all_finite(value) -> bool:
    # This runs several times a tick: a sum is finite when every entry is (a NaN or an
    # infinity makes it non-finite); only a non-finite sum needs the entry-wise check.
    if type(value) is np.ndarray and value.dtype == np.float64:
        if math.isfinite(np.add.reduce(value, axis=None)):
            return True
    return bool(np.isfinite(value).all())


class NonFiniteSignal(RuntimeError):
    """A NaN or infinity in a named signal at a time (the run stops and reports it)."""

    def __init__(self, signal: str, time: float, value):
        value = np.asarray(value, float)
        bad = np.nonzero(~np.isfinite(value))[0]
        super().__init__(
            f"non-finite value in signal '{signal}' at t = {time:.4f} s "
            f"(entries {bad[:6].tolist()}{'...' if len(bad) > 6 else ''}: "
            f"{value[bad[:3]].tolist()})")
        self.signal = signal
        self.time = time


def check_finite(signal: str, context, value):
    """Raises NonFiniteSignal unless every entry of value is finite; returns value."""
    if not _all_finite(value):
        raise NonFiniteSignal(signal, context.get_time(), value)
    return value
