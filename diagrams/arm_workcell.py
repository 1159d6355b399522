"""The arm in its workcell, for the up-front checks: kinematics, collision geometry, queries.

:class:`ArmModel` is a continuous ``MultibodyPlant`` of the arm (``ArmConfig.arm``, welded at
``X_WB``, the camera frame at ``X_FC``) in a ``SceneGraph`` with the camera housing (a box
behind the camera origin on the flange), the table under the base and the target board (and
its riser when the target lies flat above the table) as collision geometry
(:class:`ArmScene`). Adjacent links are filtered by Drake; link pairs within the clearance in
the home posture are filtered here. It answers the questions of
:mod:`vsdrake.diagrams.arm_feasibility`: camera pose and Jacobian at ``q``, the closest
unfiltered pair, how far the arm moves between two postures, and whether a link hides a
target point from the camera.
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
from pydrake.geometry import (
    Box,
    Capsule,
    CollisionFilterDeclaration,
    Cylinder,
    Ellipsoid,
    GeometrySet,
    Sphere,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
from pydrake.multibody.tree import BodyIndex, JacobianWrtVariable
from pydrake.systems.framework import DiagramBuilder
from vsdrake.diagrams.arm_model import ArmConfig, add_arm, home_positions, table_top_z

from vsdrake.geometry.se3 import pose, validate_pose

__all__ = ["ArmScene", "ArmModel"]

_log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class ArmScene:
    """What besides the arm the path must clear: the table (from ``ArmChecks``) and the target.

    Attributes
    ----------
    X_WO : (4, 4) target pose in the world, or None (no target geometry).
    points_O : (N, 3) target points in O (their bounding box, grown by ``board_margin_m``,
        is the board), or None.
    board_margin_m : margin of the board around the points [m].
    board_thickness_m : thickness of the board behind the target plane (+z_O) [m].
    """

    X_WO: np.ndarray | None = None
    points_O: np.ndarray | None = None
    board_margin_m: float = 0.01
    board_thickness_m: float = 0.005


def _shape_radius(shape) -> float:
    """Radius of a sphere around the shape's origin that contains it [m]."""
    if isinstance(shape, Sphere):
        return shape.radius()
    if isinstance(shape, Capsule):
        return shape.radius() + 0.5 * shape.length()
    if isinstance(shape, Cylinder):
        return float(np.hypot(shape.radius(), 0.5 * shape.length()))
    if isinstance(shape, Box):
        return 0.5 * float(np.linalg.norm(shape.size()))
    if isinstance(shape, Ellipsoid):
        return max(shape.a(), shape.b(), shape.c())
    return 0.5  # meshes: a conservative bound for arm links


class ArmModel:
    """The arm, its camera housing, the table and the target, for the checks (built once).

    Parameters
    ----------
    config : ArmConfig (the arm, ``X_WB``, ``X_FC``, IK settings, thresholds in ``checks``).
    scene : ArmScene or None (no target geometry).

    Raises
    ------
    ValueError
        The arm cannot be loaded (see :func:`~vsdrake.diagrams.arm_model.add_arm`).
    """

    def __init__(self, config: ArmConfig, scene: ArmScene | None = None):
        self.config, self.scene, self.checks = config, scene or ArmScene(), config.checks
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        self.model, self.camera_frame = add_arm(plant, config)
        self._add_camera_housing(plant)
        self._add_scene(plant)
        plant.Finalize()
        self.plant, self.scene_graph = plant, scene_graph
        self.diagram = builder.Build()
        self._context = self.diagram.CreateDefaultContext()
        self.plant_context = plant.GetMyMutableContextFromRoot(self._context)
        self._sg_context = scene_graph.GetMyContextFromRoot(self._context)
        self.n = plant.num_positions()
        self.q_home = home_positions(plant, config)
        self.lower, self.upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
        self._bodies = [
            plant.get_body(BodyIndex(b))
            for b in range(plant.num_bodies())
            if plant.GetCollisionGeometriesForBody(plant.get_body(BodyIndex(b)))
            and plant.get_body(BodyIndex(b)).model_instance() == self.model
        ]
        self._radius = self._body_radii()
        self._radii = np.array([self._radius[int(b.index())] for b in self._bodies])
        self._pose_cache = None
        self.collisions = self.checks.check_collisions and bool(self._bodies)
        if self.checks.check_collisions and not self._bodies:
            _log.warning(
                "arm %r has no collision geometry: clearances are not checked", config.arm.name
            )
        self.filtered_pairs = self._filter_home_contacts() if self.collisions else ()

    # --- construction -------------------------------------------------------------------
    def _add_camera_housing(self, plant) -> None:
        w, h, d = self.checks.camera_size_m
        X_BC = self.camera_frame.GetFixedPoseInBodyFrame().GetAsMatrix4()
        X_BG = X_BC @ pose(np.eye(3), [0.0, 0.0, -0.5 * d])  # behind the camera origin
        plant.RegisterCollisionGeometry(
            self.camera_frame.body(),
            RigidTransform(X_BG),
            Box(w, h, d),
            "camera_housing",
            CoulombFriction(0.5, 0.5),
        )

    def _table_top_z(self) -> float:
        return table_top_z(self.config)

    def _add_scene(self, plant) -> None:
        world, friction = plant.world_body(), CoulombFriction(0.5, 0.5)
        size, z_top = self.checks.table_size_m, self._table_top_z()
        thickness = 0.05
        X_WT = pose(
            np.eye(3), [self.config.X_WB[0, 3], self.config.X_WB[1, 3], z_top - 0.5 * thickness]
        )
        plant.RegisterCollisionGeometry(
            world, RigidTransform(X_WT), Box(size, size, thickness), "table", friction
        )
        sc = self.scene
        if sc.X_WO is None or sc.points_O is None:
            return
        X_WO, P = validate_pose(sc.X_WO, "X_WO"), np.asarray(sc.points_O, dtype=float)
        lo, hi = P.min(0) - sc.board_margin_m, P.max(0) + sc.board_margin_m
        t = sc.board_thickness_m
        centre = np.array([*(0.5 * (lo + hi))[:2], 0.5 * t])
        ext = np.array([*(hi - lo)[:2], t])
        plant.RegisterCollisionGeometry(
            world,
            RigidTransform(X_WO @ pose(np.eye(3), centre)),
            Box(*ext),
            "target_board",
            friction,
        )
        z_O = X_WO[:3, 2]
        bottom = float((X_WO @ np.append(centre + [0, 0, 0.5 * t], 1.0))[2])
        if abs(z_O[2]) > 0.99 and bottom - z_top > 0.01:  # flat above the table: a riser
            height = bottom - z_top
            corners = np.array(
                [X_WO[:3, :3] @ [x, y, 0] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])]
            )
            span = corners.max(0) - corners.min(0)
            c_W = (X_WO @ np.append(centre, 1.0))[:3]
            X_WR = pose(np.eye(3), [c_W[0], c_W[1], z_top + 0.5 * height])
            plant.RegisterCollisionGeometry(
                world, RigidTransform(X_WR), Box(span[0], span[1], height), "target_riser", friction
            )

    def _body_radii(self) -> dict:
        inspector = self.scene_graph.model_inspector()
        out = {}
        for body in self._bodies:
            r = 0.0
            for g in self.plant.GetCollisionGeometriesForBody(body):
                p = inspector.GetPoseInFrame(g).translation()
                r = max(r, float(np.linalg.norm(p)) + _shape_radius(inspector.GetShape(g)))
            out[int(body.index())] = r
        return out

    def _filter_home_contacts(self) -> tuple:
        """Filter arm link pairs closer than the clearance in the home posture."""
        self.set_positions(self.q_home)
        pairs = set()
        for p in self._query().ComputeSignedDistancePairwiseClosestPoints(self.checks.clearance_m):
            a, b = self._body_of(p.id_A), self._body_of(p.id_B)
            if a.model_instance() == self.model and b.model_instance() == self.model:
                pairs.add(tuple(sorted((a.name(), b.name()))))
        manager = self.scene_graph.collision_filter_manager(self._sg_context_mutable())
        for a, b in sorted(pairs):
            ga = self.plant.GetCollisionGeometriesForBody(self.plant.GetBodyByName(a, self.model))
            gb = self.plant.GetCollisionGeometriesForBody(self.plant.GetBodyByName(b, self.model))
            manager.Apply(
                CollisionFilterDeclaration().ExcludeBetween(GeometrySet(ga), GeometrySet(gb))
            )
        if pairs:
            _log.debug(
                "arm %r: link pairs filtered (within the clearance at home): %s",
                self.config.arm.name,
                sorted(pairs),
            )
        return tuple(sorted(pairs))

    def _sg_context_mutable(self):
        return self.scene_graph.GetMyMutableContextFromRoot(self._context)

    # --- queries --------------------------------------------------------------------------
    def set_positions(self, q: np.ndarray) -> None:
        """Set the joint positions of the model's scratch context."""
        self.plant.SetPositions(self.plant_context, np.asarray(q, dtype=float))

    def _query(self):
        return self.scene_graph.get_query_output_port().Eval(self._sg_context)

    def _body_of(self, geometry_id):
        frame = self._query().inspector().GetFrameId(geometry_id)
        return self.plant.GetBodyFromFrameId(frame)

    def camera_pose(self, q: np.ndarray) -> np.ndarray:
        """(4, 4) ``X_WC`` at joint positions ``q``."""
        self.set_positions(q)
        return self.plant.CalcRelativeTransform(
            self.plant_context, self.plant.world_frame(), self.camera_frame
        ).GetAsMatrix4()

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """(6, n) camera Jacobian ``J_WC`` (rows ``[omega; v]`` in W, at the camera origin)."""
        self.set_positions(q)
        world = self.plant.world_frame()
        return self.plant.CalcJacobianSpatialVelocity(
            self.plant_context, JacobianWrtVariable.kV, self.camera_frame, np.zeros(3), world, world
        )

    def closest_pair(self, q: np.ndarray, max_distance: float):
        """``(distance, name_A, name_B)`` of the closest unfiltered pair within
        ``max_distance`` [m] at ``q``, or None."""
        self.set_positions(q)
        query = self._query()
        pairs = query.ComputeSignedDistancePairwiseClosestPoints(max_distance)
        if not pairs:
            return None
        p = min(pairs, key=lambda p: p.distance)
        inspector = query.inspector()
        return float(p.distance), inspector.GetName(p.id_A), inspector.GetName(p.id_B)

    def _body_poses(self, q: np.ndarray) -> np.ndarray:
        """(bodies, 4, 4) poses in W of the bodies with collision geometry (last q cached)."""
        key = np.asarray(q, dtype=float).tobytes()
        if self._pose_cache is None or self._pose_cache[0] != key:
            self.set_positions(q)
            poses = np.array(
                [
                    self.plant.EvalBodyPoseInWorld(self.plant_context, b).GetAsMatrix4()
                    for b in self._bodies
                ]
            )
            self._pose_cache = (key, poses)
        return self._pose_cache[1]

    def sight_blocked(self, q: np.ndarray, X_WC: np.ndarray, radius: float,
                      margin_rad: float = 0.0):
        """The first target point an arm link hides from the camera at ``q``, or None.

        The line of sight from the camera origin to each target point (``scene``) must keep a
        distance to the arm's links that grows from 0 at the camera to ``radius + margin_rad
        * L`` [m] at the point ``L`` metres away (the cone of rays to a disc of that radius
        with the detector's clear border around it, ``margin_rad`` of angle), checked every
        5 mm.

        Returns
        -------
        None, or ``(point index, link geometry name, distance from the camera [m])``.
        """
        return self.sight_check(q, X_WC, radius, margin_rad)[0]

    def sight_check(self, q: np.ndarray, X_WC: np.ndarray, radius: float,
                    margin_rad: float = 0.0, look_m: float = 0.0):
        """:meth:`sight_blocked`, and how far the arm's links keep out of the cones.

        Parameters
        ----------
        q : numpy.ndarray
            (n,) joint positions [rad].
        X_WC : numpy.ndarray
            (4, 4) the camera pose in the world.
        radius : float
            The discs' radius [m].
        margin_rad : float
            The clear border around each disc [rad].
        look_m : float
            How far beyond the cones [m] the slack is measured.

        Returns
        -------
        tuple
            ``(blocked, slack_m)``: ``blocked`` as :meth:`sight_blocked` returns it;
            ``slack_m`` the smallest distance [m] of a link outside a cone to that cone's
            surface at a checked point of the line of sight, at most ``look_m`` (0 when
            blocked).
        """
        sc = self.scene
        if sc.X_WO is None or sc.points_O is None or not self._bodies:
            return None, float(look_m)
        self.set_positions(q)
        query = self._query()
        inspector = query.inspector()
        c = X_WC[:3, 3]
        P = (sc.X_WO[:3, :3] @ np.asarray(sc.points_O, dtype=float).T).T + sc.X_WO[:3, 3]
        slack = float(look_m)
        for j, p in enumerate(P):
            length = float(np.linalg.norm(p - c))
            reach = radius + margin_rad * length
            for s in np.arange(0.005, length - 0.005, 0.005) / length:
                x = c + s * (p - c)
                try:
                    near = query.ComputeSignedDistanceToPoint(x, s * reach + look_m + 1e-9)
                except RuntimeError:  # shapes without point distance (meshes): not checked
                    return None, 0.0
                for d in near:
                    body = self.plant.GetBodyFromFrameId(inspector.GetFrameId(d.id_G))
                    if body.model_instance() != self.model:
                        continue
                    if d.distance < s * reach:
                        return (j, inspector.GetName(d.id_G), s * length), 0.0
                    slack = min(slack, float(d.distance - s * reach))
        return None, slack

    def point_step(self, q_a: np.ndarray, q_b: np.ndarray) -> float:
        """Upper bound [m] on how far a point of the arm's collision geometry moves from
        ``q_a`` to ``q_b`` (body origin motion plus rotation angle times the body's radius)."""
        if not self._bodies:
            return 0.0
        Xa = self._body_poses(q_a)
        Xb = self._body_poses(q_b)
        cos = (np.einsum("kij,kij->k", Xa[:, :3, :3], Xb[:, :3, :3]) - 1.0) / 2.0
        angle = np.arccos(np.clip(cos, -1.0, 1.0))
        move = np.linalg.norm(Xb[:, :3, 3] - Xa[:, :3, 3], axis=1)
        return float(np.max(move + angle * self._radii))
