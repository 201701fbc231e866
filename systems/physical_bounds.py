"""The physical bounds of a run's parameters, shared by several declared fields
(systems/declared.py declares the fields; these numbers come from the physics of a run,
not from the shipped values, which sit far inside them).
"""

# A value outside is refused with the
# bound in the message instead of overflowing, hanging or tripping a Drake assertion
# mid-run.
#
# Masses (kg; the same bound for M_o's eigenvalues, kg and kg m^2, and M_j_diagonal,
# kg m^2): 10 t is far beyond anything a grasp holds (the shipped objects weigh 0.3 to
# 2 kg). The weight preload already sags the default bushings by m g / k = 4.9 m at
# 1e4 kg, and at 1e300 kg the bushing forces overflow to NaN in the first tick.
MASS_MAX_KG = 1e4
# Translational stiffness (N/m; bushings, K_o): 1e9 N/m is steel-on-steel contact, so a
# stiffer bushing is a weld. Rotational (N m/rad; bushings, K_o, K_j): the same spring at
# a 0.1 m lever arm, 1e9 x 0.1^2.
FORCE_STIFFNESS_MAX, TORQUE_STIFFNESS_MAX = 1e9, 1e7
# Damping (N s/m; N m s/rad for the torque terms and B_j): the critical damping
# 2 sqrt(k m) of the stiffest bushing on the heaviest object is 2 sqrt(1e9 x 1e4) = 6e6
# N s/m; 1e7 bounds every damping that is not a weld. Torque: the same at 0.1 m, 1e5.
FORCE_DAMPING_MAX, TORQUE_DAMPING_MAX = 1e7, 1e5
# The damped least-squares lambda of primary_damping: lambda^2 is added to J J^T, whose
# entries are of the order of the reach squared (1 m^2); at lambda = 1e3 the primary task
# is scaled down by 1e-6 already (and lambda^2 overflows for lambda > 1e154).
PRIMARY_DAMPING_MAX = 1e3
# Force-loop gains: k_P, k_I and the internal-wrench force gains turn a force error (N)
# into an object acceleration ((m/s^2)/N, and per second for k_I): 1e6 commands 1 km/s^2
# for a 1 mN error, beyond any stable loop at the fastest controller rate. The torque
# rows of the internal wrench are scaled by the bushings' force/torque stiffness ratio
# (1e4 / 1e2 by default), so they get 1e8.
FORCE_GAIN_MAX, TORQUE_GAIN_MAX = 1e6, 1e8
# Simulated time (s): the loggers keep every controller tick in memory (about 1.5 kB per
# tick on the two arms: an hour at 2 kHz is 11 GB), so runs longer than an hour do not
# fit; the longest shipped scenario is 60 s. The same bound holds for a reference ramp.
DURATION_MAX_S = 3600.0
# Plant step (s): below 1 us a 10 s run is 1e7 discrete plant steps (hours; a step of
# 1e-300 s never ends), above 0.1 s no bushing mode (11 Hz on the default grasp) is
# resolved. The controller's period is a whole multiple of it, so its rate is at most
# 1 / time_step = 1e6 Hz; below 1 Hz the controller reacts slower than any grasp mode.
TIME_STEP_S = (1e-6, 0.1)
CONTROLLER_RATE_HZ = (1.0, 1e6)
# The times of reference steps and ramps (s) are knots of a trajectory: between 0 and the
# shortest plant step a time is 0 to the simulation (and 1e-300 s is a knot Drake refuses
# as too close to the one at 0); later than the longest run, t and t + 1 s are one number
# at 1e300 s.
MOMENT_MIN_S = TIME_STEP_S[0]
# Environment bodies (m): from 1 mm (the hydroelastic mesh resolution is the smallest
# side) to 100 m, a floor. Their hydroelastic modulus (Pa) at most 1e12, stiffer than
# diamond (1.2e12 Pa: rigid is the compliance to use); their Hunt-Crossley dissipation
# (s/m) at most 1e4, where a 0.1 mm/s approach doubles the contact force.
BODY_SIZE_M = (1e-3, 100.0)
HYDROELASTIC_MODULUS_MAX_PA, DISSIPATION_MAX_S_PER_M = 1e12, 1e4
# Drake's point-contact parameters (m and m/s): a penetration of a metre or a stiction
# speed of 1 m/s is no contact model at all.
PENETRATION_ALLOWANCE_MAX_M, STICTION_TOLERANCE_MAX_M_PER_S = 1.0, 1.0
