"""The per-tick math of the controller, one module per equation family, compiled with numba.

Each function here is the one implementation of its equation that runs: the LeafSystems of
systems/ call them one by one, the fused stack (systems/tick.py) calls the same functions in
the same order inside one compiled call. Nothing here knows about Drake.

- small_linalg: the small dense products and Cholesky solves the others use;
- so3: log / exp maps of SO(3), quaternions, projection onto SO(3);
- grasp: G and h of eqs. (3)-(4), the rigid-body fit of eq. (19);
- annihilator: the explicit annihilators of Section IV, the numerical one, eq. (10);
- estimation: the object pose from the contacts, eq. (19), eq. (18);
- squeeze: eq. (15) and the internal-wrench PI;
- impedance: eqs. (20)-(22);
- layout: the one description of every flat buffer and telemetry vector;
- status: the status codes the compiled functions return and their messages.
"""
