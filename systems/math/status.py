"""Status codes of the compiled functions, and the errors they stand for.

Compiled code cannot raise a descriptive exception, so a function that meets an input it
cannot use returns one of these codes and the Python caller raises the matching exception, whose
message names the bad value (`MESSAGES`; the one mapping is
`closed_chain.status_error`). Free of numba so that error helpers sit at the bottom of the
import graph.
"""

OK = 0
COINCIDENT_CONTACTS = 1       # two contact points coincide: no unit vector u_ij (15)
COLLINEAR_CONTACTS = 2        # three finger contacts on one line (eq. 13)
PARALLEL_CONTACT_VECTORS = 3  # every pair r_i, r_j parallel (eq. 12 has no renumbering)
INERTIA_NOT_SPD = 4           # M not symmetric positive definite (Cholesky failed)
SINGULAR_GRASP = 5            # G^T G singular where the internal-wrench projector needs it
BUSHING_OUT_OF_RANGE = 6      # relative rotation near pi or pitch near 90 deg (bushing law)
SENSOR_FAULT_STOP = 7         # the F/T fault monitor stops the run (math.sensor_monitor's
                              # stop code says which sensor and why: SensorFaultStop)
FILTER_DIVERGED = 8           # the object-state filter diverged (math.object_filter's
                              # reason in its state: ObjectFilterDiverged, a sensor fault)
NOT_FINITE = 9                # a compiled step's output holds a NaN or an infinity (from
                              # an input that does): the caller names that input

MESSAGES = {
    COINCIDENT_CONTACTS: "two contact points coincide: no direction for the squeeze (15)",
    COLLINEAR_CONTACTS: "finger contacts are collinear; a three-finger grasp needs contacts "
                        "that span a plane",
    PARALLEL_CONTACT_VECTORS: "every pair of contact vectors r_i is parallel (the contacts "
                              "are collinear with O)",
    INERTIA_NOT_SPD: "the joint-space inertia matrix M is not symmetric positive definite",
    SINGULAR_GRASP: "G^T G is singular: the grasp does not fix the object (internal wrench)",
    BUSHING_OUT_OF_RANGE: "a bushing's relative rotation is near pi or its pitch near "
                          "+-90 deg, outside the compiled bushing law's range",
    NOT_FINITE: "a compiled step's output is not finite (a NaN or an infinity came in)",
    FILTER_DIVERGED: "the object-state filter diverged (its covariance not finite or not "
                     "positive definite, or its innovation beyond the gate too long)",
}
