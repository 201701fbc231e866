"""ObjectContactWrench: the true contact wrench on the object, from the plant's contact results.

    F_c = sum_k [ f_k ;  tau_k + (p_WCk - p_WO) x f_k ]

over every contact k that touches the object body: f_k (N) the contact force ON the object
at the contact point Ck (p_WCk, m), tau_k (N m) the moment about Ck that comes with it
(zero for a point pair, the torque part of the hydroelastic spatial force otherwise), p_WO
the position of the object's body origin O. F_c = [force (N); moment about O (N m)],
expressed in the world frame W, force before moment (the project's ordering; Drake's
SpatialForce is [moment; force] and is converted here).

This is ground truth for checking only, read from the simulator: the controller never sees
it; it estimates the external wrench on the object from the hand force/torque sensors with
eq. (18) (WrenchEstimator). When the only external wrench on the object is contact with its
environment (a table, an obstacle), the estimate of (18) should match this output.

Drake's conventions (pydrake 1.51.1 docstrings, `help(PointPairContactInfo)`,
`help(HydroelasticContactInfo)`, the same text as multibody/plant/*_contact_info.h):
- PointPairContactInfo: "contact_force(): Returns the contact force f_Bc_W on B at contact
  point C expressed in the world frame W"; "contact_point(): Returns the position p_WC of
  the contact point C in the world frame W". The object gets +f_Bc_W when it is body B,
  -f_Bc_W when it is body A (both at C). Bodies by bodyA_index()/bodyB_index().
- HydroelasticContactInfo: "The two geometries, denoted M and N (and obtainable via
  contact_surface().id_M() and contact_surface().id_N()) are attached to bodies A and B,
  respectively"; "F_Ac_W(): Gets the spatial force applied on body A, at the centroid point
  C of the surface mesh M, and expressed in the world frame W. The position p_WC of the
  centroid point C in the world frame W can be obtained with contact_surface().centroid()".
  Note the sign is the opposite of the point pair's: the object gets +F_Ac_W when its
  geometry is id_M, -F_Ac_W when it is id_N. Hydroelastic contacts name geometries, not
  bodies, hence `object_geometry_ids` (and the robot bodies' collision geometries, found
  from the plant with GetCollisionGeometriesForBody).
- DeformableContactInfo touching the object or the robot is refused (RuntimeError): it is
  not summed here.

Timing: with the plant's sampled output ports (MultibodyPlantConfig.use_sampled_output_ports,
default True) the contact results are those of the last step, computed at the previous
state, while `plant_state` is the current state, so p_WO is one step (v * time_step) ahead
of the contact points. At rest this is nothing; it is exact with unsampled ports.

Also, for checking the scene rather than the object:
- ``object_contact_force_count``: how many contacts (point pairs plus hydroelastic
  surfaces) touch the object at this step.
- ``robot_contact_force_N``: sum of |f| over the contacts that touch any body of
  `robot_body_indices` (a contact between two robot bodies counts once). With the arms'
  collisions filtered it must stay 0.

Ports:
- input  ``contact_results``: ContactResults (abstract), from
  `plant.get_contact_results_output_port()`.
- input  ``plant_state``: [q; v] of the plant, from `plant.get_state_output_port()` (for
  p_WO only).
- output ``object_contact_wrench_true``: F_c, 6, [N; N m], world frame, moment about O.
- output ``object_contact_force_count``: 1, the number of contacts on the object.
- output ``robot_contact_force_N``: 1, N.
"""

from __future__ import annotations

from typing import Iterable, NamedTuple

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import ContactResults
from pydrake.multibody.tree import BodyIndex

from systems.leaf_system import WitnessFreeLeafSystem
from systems.multibody.plant_scratch import declare_plant_scratch


class ContactTerm(NamedTuple):
    """One contact's share of the wrench on a body: force_W (N) on the body, applied at
    point_W (m, world), with moment_W (N m) about that point; all in the world frame."""

    force_W: np.ndarray
    point_W: np.ndarray
    moment_W: np.ndarray


def contact_wrench_about(p_WO, terms: Iterable[ContactTerm]) -> np.ndarray:
    """[sum f; sum tau + (p_WC - p_WO) x f]: the total wrench of `terms` about point O
    (module docstring), [force (N); moment (N m)] in the world frame."""
    p_WO = np.asarray(p_WO, float)
    wrench = np.zeros(6)
    for term in terms:
        wrench[:3] += term.force_W
        wrench[3:] += term.moment_W + np.cross(term.point_W - p_WO, term.force_W)
    return wrench


def point_pair_terms(infos, body_index) -> list[ContactTerm]:
    """The point pairs among `infos` (PointPairContactInfo) that touch body `body_index`,
    as forces on that body: +f_Bc_W if it is body B, -f_Bc_W if it is body A."""
    index = int(body_index)
    terms = []
    for info in infos:
        a, b = int(info.bodyA_index()), int(info.bodyB_index())
        if index not in (a, b):
            continue
        sign = 1.0 if b == index else -1.0
        terms.append(ContactTerm(sign * np.asarray(info.contact_force()),
                                 np.asarray(info.contact_point()), np.zeros(3)))
    return terms


def hydroelastic_terms(infos, geometry_ids) -> list[ContactTerm]:
    """The hydroelastic contacts among `infos` (HydroelasticContactInfo) with a geometry in
    `geometry_ids` (one body's), as spatial forces on that body at the surface centroid:
    +F_Ac_W if the geometry is id_M (body A), -F_Ac_W if it is id_N (body B)."""
    terms = []
    for info in infos:
        surface = info.contact_surface()
        on_m, on_n = surface.id_M() in geometry_ids, surface.id_N() in geometry_ids
        if not (on_m or on_n):
            continue
        sign = 1.0 if on_m else -1.0
        F_Ac_W = info.F_Ac_W()
        terms.append(ContactTerm(sign * F_Ac_W.translational(), np.asarray(surface.centroid()),
                                 sign * F_Ac_W.rotational()))
    return terms


def _point_pairs(results: ContactResults):
    return (results.point_pair_contact_info(i)
            for i in range(results.num_point_pair_contacts()))


def _hydroelastics(results: ContactResults):
    return (results.hydroelastic_contact_info(i)
            for i in range(results.num_hydroelastic_contacts()))


class ObjectContactWrench(WitnessFreeLeafSystem):
    """The true contact wrench on the object, for checking eq. (18) (module docstring)."""

    def __init__(self, plant, object_body, object_geometry_ids, robot_body_indices=()):
        super().__init__()
        if not plant.is_finalized():
            raise ValueError("ObjectContactWrench needs a finalized plant")
        if object_body.index() == plant.world_body().index():
            raise ValueError("object_body is the world body; pass the object's body")
        geometry_ids = list(object_geometry_ids)
        if not geometry_ids:
            raise ValueError(
                f"object_geometry_ids is empty; pass the collision geometries of body "
                f"{object_body.name()!r}: plant.GetCollisionGeometriesForBody(object_body)")
        on_body = set(plant.GetCollisionGeometriesForBody(object_body))
        extra = [g for g in geometry_ids if g not in on_body]
        missing = [g for g in on_body if g not in set(geometry_ids)]
        if extra or missing:
            raise ValueError(
                f"object_geometry_ids must be the collision geometries of body "
                f"{object_body.name()!r}: not on it {extra}, on it but not given {missing}")
        robot = []
        for i in robot_body_indices:
            try:
                k = int(i)
            except (TypeError, ValueError):
                raise ValueError(f"robot_body_indices holds {i!r}, not a body index") from None
            if not 0 < k < plant.num_bodies() or k == int(object_body.index()):
                raise ValueError(
                    f"robot_body_indices holds {k}: a robot body index must be in "
                    f"1..{plant.num_bodies() - 1} (0 is the world) and not the object's "
                    f"({int(object_body.index())})")
            robot.append(k)
        self._plant, self._body = plant, object_body
        self._object_index = int(object_body.index())
        self._object_geometries = frozenset(geometry_ids)
        self._robot_bodies = frozenset(robot)
        self._robot_geometries = frozenset(
            g for k in robot
            for g in plant.GetCollisionGeometriesForBody(plant.get_body(BodyIndex(k))))

        self.contact_results_input = self.DeclareAbstractInputPort(
            "contact_results", AbstractValue.Make(ContactResults()))
        self.plant_state_input = self.DeclareVectorInputPort(
            "plant_state", plant.num_multibody_states())
        self._scratch = declare_plant_scratch(self, plant, self.plant_state_input,
                                              "plant_state")
        contacts = {self.contact_results_input.ticket()}
        self.object_wrench_output = self.DeclareVectorOutputPort(
            "object_contact_wrench_true", 6, self._calc_wrench,
            prerequisites_of_calc=contacts | {self._scratch.ticket()})
        self.object_contact_count_output = self.DeclareVectorOutputPort(
            "object_contact_force_count", 1, self._calc_count, prerequisites_of_calc=contacts)
        self.robot_force_output = self.DeclareVectorOutputPort(
            "robot_contact_force_N", 1, self._calc_robot_force, prerequisites_of_calc=contacts)

    def object_terms(self, results: ContactResults) -> list[ContactTerm]:
        """Every contact on the object in `results`, as forces on the object."""
        self._refuse_deformable(results)
        return (point_pair_terms(_point_pairs(results), self._object_index)
                + hydroelastic_terms(_hydroelastics(results), self._object_geometries))

    def robot_force_sum(self, results: ContactResults) -> float:
        """Sum of |f| (N) over the contacts touching a robot body, each counted once."""
        self._refuse_deformable(results)
        total = 0.0
        for info in _point_pairs(results):
            if {int(info.bodyA_index()), int(info.bodyB_index())} & self._robot_bodies:
                total += float(np.linalg.norm(info.contact_force()))
        for info in _hydroelastics(results):
            surface = info.contact_surface()
            if {surface.id_M(), surface.id_N()} & self._robot_geometries:
                total += float(np.linalg.norm(info.F_Ac_W().translational()))
        return total

    def _refuse_deformable(self, results):
        watched = self._object_geometries | self._robot_geometries
        for i in range(results.num_deformable_contacts()):
            info = results.deformable_contact_info(i)
            if {info.id_A(), info.id_B()} & watched:
                raise RuntimeError(
                    f"deformable contact {i} (geometries {info.id_A()} and {info.id_B()}) "
                    f"touches the object or the robot; ObjectContactWrench does not sum "
                    f"deformable contacts")

    def _calc_wrench(self, context, output):
        results = self.contact_results_input.Eval(context)
        p_WO = self._plant.EvalBodyPoseInWorld(self._scratch.Eval(context),
                                               self._body).translation()
        output.SetFromVector(contact_wrench_about(p_WO, self.object_terms(results)))

    def _calc_count(self, context, output):
        output.SetAtIndex(0, len(self.object_terms(self.contact_results_input.Eval(context))))

    def _calc_robot_force(self, context, output):
        output.SetAtIndex(0, self.robot_force_sum(self.contact_results_input.Eval(context)))
