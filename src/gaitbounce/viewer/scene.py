"""3-D inspection of gaits with meshcat, built on `pinocchio.visualize.MeshcatVisualizer`.

A gait is shown as the robot would crawl it on one soil: both arms follow the sampled joint
trajectory (constant joint speed, sensor rate; see `gaitbounce.model.gait.sample_trajectory`) and the
whole body pitches by the gait bounce B of Eq. 3/4 computed on that soil by the `Evaluator`.
The pitch is a rotation about the x axis through the back contact point (0, -l, -r), the pivot
of Eq. 3, so B > 0 lifts the front: a point at height z_rel and lever y_rel = y + l about the
pivot goes to z_rel' = y_rel sin B + z_rel cos B. With B = atan((d - s) / (l + y)) (the
"geometric" reading of Eq. 4, d = -r - z the fingertip's depth below the resting ground and s
its Bekker sinkage, Eq. 1) the pitched fingertip ends exactly s cos B below the ground plane
z = -r: it rests sunk into the soil, which is what the viewer shows.

The scene: the robot's visual geometry (its collision geometry is loaded too, hidden, and can be
switched on in meshcat's controls); a ground slab at z = -r coloured by the soil (`soil_color`);
the left and right fingertip paths in the world frame, red where the tip is in contact (alpha of
Eq. 6) and blue in the air, with touch-down (green) and lift-off (orange) marks; a red disc under
each fingertip while it is in contact. With culling (`cull_agents`), each via a culling agent
removes is shown as a translucent ghost of the robot in the rejected pose with the colliding links
in red; the animation plays the gait as culled (the gait the GA scores).

Two outputs share one scene description (`GaitScene`):

* `serve_loopback()` starts meshcat's ZMQ/websocket bridge in a child process bound to 127.0.0.1
  only (the stock `meshcat-server` listens on every interface), and `GaitScene.play` drives it in
  real time from Python; `ViewerServer.close` (also on Ctrl-C) terminates the child.
* `export_html()` records the same scene and a meshcat `Animation` without any server (a
  `RecordingWindow` keeps the scene tree as the server would) and writes one self-contained HTML
  file (meshcat's bundled `main.min.js` inlined, no external URL). Opening it plays the
  animation in a loop; a fragment `#t=SECONDS` (gait time) freezes it at that instant, which the
  browser test and the README screenshot use.
"""

from __future__ import annotations

import base64
import math
import os
import re
import selectors
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gaitbounce import files
from gaitbounce.errors import GaitbounceError

if TYPE_CHECKING:
    import meshcat

    from gaitbounce.collision.cull import CullResult
    from gaitbounce.model.evaluator import EvaluatorSettings
    from gaitbounce.model.gait import Gait
    from gaitbounce.model.robot import Robot
    from gaitbounce.model.soils import Soil

__all__ = [
    "GaitMotion",
    "GaitScene",
    "RecordingWindow",
    "ViewerError",
    "ViewerServer",
    "base_poses",
    "export_html",
    "gait_motion",
    "pitch_transform",
    "serve_loopback",
    "soil_color",
]

ROOT = "gaitbounce"
"""Name of the meshcat node under which every gait is drawn."""

COMPARE_SPACING_M = 0.35
"""Lateral (x) distance between gaits shown side by side, m."""

CONTACT_COLOR = (0.85, 0.1, 0.1)
AIR_COLOR = (0.15, 0.35, 0.9)
TOUCHDOWN_COLOR = (0.1, 0.7, 0.2)
LIFTOFF_COLOR = (1.0, 0.55, 0.0)
CULLED_COLOR = (1.0, 0.0, 0.0, 0.9)
GHOST_COLOR = (0.6, 0.6, 0.6, 0.3)

# Ground colours by soil family, matched on the soil's name (first match wins).
_SOIL_FAMILIES: tuple[tuple[str, tuple[float, float, float]], ...] = (
    ("snow", (0.90, 0.93, 0.97)),
    ("clay", (0.58, 0.43, 0.36)),
    ("loam", (0.50, 0.42, 0.32)),
    ("sand", (0.86, 0.78, 0.58)),
)
_RIGID_COLOR = (0.55, 0.55, 0.55)
_OTHER_COLOR = (0.45, 0.50, 0.35)

_SERVER_START_TIMEOUT_S = 20.0

CAMERA_VIEWS = {
    "three_quarter": (-0.75, 0.85, 0.55),
    "side": (-1.0, 0.0, 0.12),
    "front": (0.0, 1.0, 0.3),
    "top": (-0.05, 0.0, 1.0),
}
"""Camera directions (world frame, from the target towards the eye): front left, left side..."""


class ViewerError(GaitbounceError):
    """The viewer cannot start its server, or cannot write the HTML file."""


# ------------------------------------------------------------------------- geometry
def soil_color(soil: Soil) -> tuple[float, float, float]:
    """RGB colour (0..1) of the ground for a soil: snow white, sand tan, loam brown, rigid grey.

    Within a family the colour is blended towards white by n / 3 x 25 % (n the sinkage exponent,
    0 < n < 3), so soils of one family with different n look different.
    """
    if soil.rigid:
        return _RIGID_COLOR
    name = soil.name.lower()
    base = next((rgb for key, rgb in _SOIL_FAMILIES if key in name), _OTHER_COLOR)
    blend = 0.25 * min(max(soil.n / 3.0, 0.0), 1.0)
    return tuple(float(c + (1.0 - c) * blend) for c in base)  # type: ignore[return-value]


def pitch_transform(
    bounce_rad: np.ndarray, body_radius_m: float, body_length_m: float
) -> np.ndarray:
    """Transforms (..., 4, 4) of the pitched body: rotation B about x through (0, -l, -r).

    T = Trans(p) Rx(B) Trans(-p), p = (0, -l, -r), the back contact point of Eq. 3. B > 0 lifts
    the front (the fingertip's side, y > -l).

    Args:
        bounce_rad: (...) gait bounce B, rad.
        body_radius_m: r, m.
        body_length_m: l, m.

    Returns:
        (..., 4, 4) transforms from the body frame to the world frame.

    """
    b = np.asarray(bounce_rad, dtype=float)
    c, s = np.cos(b), np.sin(b)
    out = np.zeros((*b.shape, 4, 4))
    out[..., 0, 0] = 1.0
    out[..., 1, 1] = c
    out[..., 1, 2] = -s
    out[..., 2, 1] = s
    out[..., 2, 2] = c
    out[..., 3, 3] = 1.0
    pivot = np.array([0.0, -body_length_m, -body_radius_m])
    # translation = p - R p
    out[..., :3, 3] = pivot - np.einsum("...ij,j->...i", out[..., :3, :3], pivot)
    return out


def base_poses(
    bounce_rad: np.ndarray,
    body_radius_m: float,
    body_length_m: float,
    offset_m: Sequence[float] = (0.0, 0.0, 0.0),
) -> np.ndarray:
    """Free-flyer poses [x, y, z, qx, qy, qz, qw] of the pitched body, (..., 7).

    Args:
        bounce_rad: (...) gait bounce B, rad.
        body_radius_m: r, m.
        body_length_m: l, m.
        offset_m: (3,) world offset of the whole robot, m (gaits side by side).

    Returns:
        (..., 7) Pinocchio free-flyer configurations (position m, unit quaternion).

    """
    b = np.asarray(bounce_rad, dtype=float)
    transform = pitch_transform(b, body_radius_m, body_length_m)
    pose = np.zeros((*b.shape, 7))
    pose[..., :3] = transform[..., :3, 3] + np.asarray(offset_m, dtype=float)
    pose[..., 3] = np.sin(0.5 * b)
    pose[..., 6] = np.cos(0.5 * b)
    return pose


def _apply(transform: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply (..., 4, 4) transforms to (..., 3) points."""
    return np.einsum("...ij,...j->...i", transform[..., :3, :3], points) + transform[..., :3, 3]


# ------------------------------------------------------------------------- one gait's motion
@dataclass(frozen=True)
class GaitMotion:
    """One gait ready to show: samples, bounce on one soil, world fingertip paths.

    Attributes:
        gait: the gait as given.
        soil: the soil the bounce is computed on.
        time_s: (N,) sample times, s (N valid samples of one cycle).
        q: (N, 3) left-arm joint angles, rad (as evaluated: after culling and clipping).
        bounce_rad: (N,) gait bounce B on the soil, rad (Eq. 3, 4).
        sinkage_m: (N,) fingertip sinkage on the soil, m (Eq. 1).
        contact: (N,) bool, fingertip in ground contact (alpha).
        tip_body_m: (N, 3) left fingertip in the body frame, m.
        tip_world_m: (N, 3) left fingertip in the world frame after the pitch and offset, m.
        configurations: (N, nq) Pinocchio configurations (free-flyer base pitched by B).
        offset_m: (3,) world offset of this robot, m.
        sample_rate_hz: sensor rate of the samples, Hz.
        cull: the `CullResult` when the gait was culled for display, else None.

    """

    gait: Gait
    soil: Soil
    time_s: np.ndarray
    q: np.ndarray
    bounce_rad: np.ndarray
    sinkage_m: np.ndarray
    contact: np.ndarray
    tip_body_m: np.ndarray
    tip_world_m: np.ndarray
    configurations: np.ndarray
    offset_m: np.ndarray
    sample_rate_hz: float
    cull: CullResult | None = None

    @property
    def duration_s(self) -> float:
        """Time of the last sample, s (the animation's length)."""
        return float(self.time_s[-1])

    @property
    def tip_world_right_m(self) -> np.ndarray:
        """(N, 3) right fingertip in the world frame, m: the left one mirrored in x = offset_x."""
        right = self.tip_world_m.copy()
        right[:, 0] = 2.0 * self.offset_m[0] - right[:, 0]
        return right

    def frame_at(self, t_s: float) -> int:
        """Index of the sample shown at time `t_s` (s), the cycle repeating."""
        n = len(self.time_s)
        period = n / self.sample_rate_hz
        return min(math.floor((t_s % period) * self.sample_rate_hz + 1e-9), n - 1)


def gait_motion(
    robot: Robot,
    gait: Gait,
    soil: Soil,
    *,
    settings: EvaluatorSettings | None = None,
    offset_m: Sequence[float] = (0.0, 0.0, 0.0),
    cull_agents: str | Sequence[str] | None = None,
) -> GaitMotion:
    """Evaluate `gait` on `soil` and turn it into what the viewer draws.

    Args:
        robot: the robot.
        gait: the gait.
        soil: the soil the bounce (Eq. 4) is computed on.
        settings: evaluator settings (joint speed, sample rate, bounce model); default settings.
        offset_m: (3,) world offset, m.
        cull_agents: culling agents (`gaitbounce.collision.agents.AGENTS`, "paper", "all") to cull the
            gait with before it is shown; None shows the gait as given (clipped to the limits).

    Returns:
        The `GaitMotion`.

    Raises:
        GaitbounceError: a bad gait, soil, setting or agent name.

    """
    from gaitbounce.model.evaluator import Evaluator

    cull = culler = None
    if cull_agents is not None:
        from gaitbounce.collision.cull import cull_genomes, make_culler

        cull = cull_genomes(robot, gait.genome, cull_agents)  # what to draw
        culler = make_culler(robot, cull_agents)  # the same culling, inside the Evaluator

    # The Evaluator needs two soils (Eq. 5 compares pairs); one soil twice gives its bounce.
    evaluation = Evaluator(robot, [soil, soil], settings, cull=culler).evaluate_gait(gait)
    traj = evaluation.trajectory
    n = int(traj.lengths[0])
    p = robot.params
    bounce_rad = evaluation.bounce[0, 0, :n]
    offset = np.asarray(offset_m, dtype=float)
    transform = pitch_transform(bounce_rad, p.body_radius_m, p.body_length_m)
    tip_body = evaluation.fingertip[0, :n]
    tip_world = _apply(transform, tip_body) + offset
    base = base_poses(bounce_rad, p.body_radius_m, p.body_length_m, offset)
    q = traj.q[0, :n]
    configurations = _configurations(robot, q, base)
    return GaitMotion(
        gait=gait,
        soil=soil,
        time_s=traj.time_s[:n].copy(),
        q=q.copy(),
        bounce_rad=bounce_rad.copy(),
        sinkage_m=evaluation.sinkage[0, 0, :n].copy(),
        contact=evaluation.contact[0, :n].copy(),
        tip_body_m=tip_body.copy(),
        tip_world_m=tip_world,
        configurations=configurations,
        offset_m=offset,
        sample_rate_hz=float(traj.sample_rate_hz),
        cull=cull,
    )


def _configurations(robot: Robot, q: np.ndarray, base: np.ndarray) -> np.ndarray:
    """Pinocchio configurations (N, nq) from left-arm angles (N, 3) rad and base poses (N, 7).

    The batched form of `Robot.full_configuration`: both arms get the same angles (the URDF's
    mirrored axes make the right arm the mirror image).
    """
    import pinocchio as pin

    from gaitbounce.model.robot import ARM_JOINTS, SIDES

    model = robot.model
    out = np.tile(pin.neutral(model), (len(q), 1))
    out[:, :7] = base
    for side in SIDES:
        for k, name in enumerate(ARM_JOINTS):
            out[:, model.joints[model.getJointId(f"{side}_{name}")].idx_q] = q[:, k]
    return out


# ------------------------------------------------------------------------- the scene
def _hex(rgb: Sequence[float]) -> int:
    return (int(rgb[0] * 255) << 16) + (int(rgb[1] * 255) << 8) + int(rgb[2] * 255)


def _node_name(index: int, gait: Gait) -> str:
    safe = re.sub(r"[^A-Za-z0-9_-]", "_", gait.name) or "gait"
    return f"{ROOT}/{index}_{safe}"


def _translation(point: Sequence[float], scale: float = 1.0) -> np.ndarray:
    matrix = np.eye(4)
    matrix[:3, :3] *= scale
    matrix[:3, 3] = point
    return matrix


class GaitScene:
    """The meshcat scene of one or more gaits (side by side), drawn through Pinocchio.

    Args:
        robot: the robot.
        motions: the gaits to show (`gait_motion`), each with its own offset.
        viewer: a `meshcat.Visualizer`: connected to a server, or on a `RecordingWindow`.

    """

    def __init__(
        self,
        robot: Robot,
        motions: Sequence[GaitMotion],
        viewer: meshcat.Visualizer,
        view: str = "three_quarter",
    ):
        from pinocchio.visualize import MeshcatVisualizer

        if view not in CAMERA_VIEWS:
            raise ViewerError(f"unknown camera view {view!r}; valid: {', '.join(CAMERA_VIEWS)}")
        if not motions:
            raise ViewerError("nothing to show: give at least one gait")
        self.robot = robot
        self.motions = tuple(motions)
        self.viewer = viewer
        self.visualizers = []
        self._markers: list[list[str]] = []
        viewer["/Grid"].set_property("visible", False)
        viewer["/Axes"].set_property("visible", False)
        for index, motion in enumerate(self.motions):
            node = _node_name(index, motion.gait)
            viz = MeshcatVisualizer(robot.model, robot.collision_model, robot.visual_model)
            viz.initViewer(viewer=viewer)
            viz.loadViewerModel(rootNodeName=f"{node}/robot")
            self.visualizers.append(viz)
            self._draw_ground(node, motion)
            self._draw_paths(node, motion)
            self._markers.append(self._draw_markers(node))
            if motion.cull is not None:
                self._draw_culled(node, motion)
        self.set_camera(view)
        self.show(0.0)

    # -------------------------------------------------------------- static parts
    def _draw_ground(self, node: str, motion: GaitMotion) -> None:
        import meshcat.geometry as mg

        p = self.robot.params
        depth = 0.02
        size = (0.30, 0.45, depth)
        centre = motion.offset_m + np.array([0.0, -0.5 * p.body_length_m, -p.body_radius_m])
        centre[2] -= 0.5 * depth
        material = mg.MeshLambertMaterial(color=_hex(soil_color(motion.soil)), opacity=0.8)
        self.viewer[f"{node}/ground"].set_object(mg.Box(size), material)
        self.viewer[f"{node}/ground"].set_transform(_translation(centre))

    def _draw_paths(self, node: str, motion: GaitMotion) -> None:
        import meshcat.geometry as mg

        colors = np.where(motion.contact[:, None], CONTACT_COLOR, AIR_COLOR).astype(np.float32)
        for side, tips in (("left", motion.tip_world_m), ("right", motion.tip_world_right_m)):
            points = tips.T.astype(np.float32)
            geometry = mg.PointsGeometry(points, colors.T)
            line = mg.Line(geometry, mg.LineBasicMaterial(vertexColors=True))
            self.viewer[f"{node}/path/{side}/line"].set_object(line)
            self.viewer[f"{node}/path/{side}/dots"].set_object(
                mg.PointCloud(points, colors.T, size=0.005)
            )
            change = np.flatnonzero(np.diff(motion.contact.astype(int)))
            for k in change:
                down = bool(motion.contact[k + 1])
                color = TOUCHDOWN_COLOR if down else LIFTOFF_COLOR
                label = f"{'touchdown' if down else 'liftoff'}_{k + 1}"
                path = f"{node}/phases/{side}/{label}"
                self.viewer[path].set_object(
                    mg.Sphere(0.004), mg.MeshLambertMaterial(color=_hex(color))
                )
                self.viewer[path].set_transform(_translation(tips[k + 1]))

    def _draw_markers(self, node: str) -> list[str]:
        import meshcat.geometry as mg

        paths = []
        disc = mg.Cylinder(0.002, 0.012)  # meshcat cylinders stand along y: turn to z below
        for side in ("left", "right"):
            path = f"{node}/contact/{side}"
            self.viewer[f"{path}/disc"].set_object(
                disc, mg.MeshLambertMaterial(color=_hex(CONTACT_COLOR))
            )
            turn = np.eye(4)
            turn[1:3, 1:3] = [[0.0, -1.0], [1.0, 0.0]]
            self.viewer[f"{path}/disc"].set_transform(turn)
            paths.append(path)
        return paths

    def _draw_culled(self, node: str, motion: GaitMotion) -> None:
        import pinocchio as pin
        from pinocchio.visualize import MeshcatVisualizer

        for via, pose_deg, links in culled_poses(self.robot, motion.cull):
            ghost = MeshcatVisualizer(
                self.robot.model, self.robot.collision_model, self.robot.visual_model
            )
            ghost.initViewer(viewer=self.viewer)
            ghost.viewerRootNodeName = f"{node}/culled/via{via}"
            ghost.viewerVisualGroupName = f"{ghost.viewerRootNodeName}/visuals"
            ghost.viewerCollisionGroupName = f"{ghost.viewerRootNodeName}/collisions"
            ghost.display_collisions = False
            ghost.display_visuals = True
            ghost.display_frames = False
            for obj in self.robot.visual_model.geometryObjects:
                link = obj.name.rsplit("_", 1)[0]
                if link == "body" and link not in links:
                    continue  # the ghost's body would cover the robot's own body
                color = CULLED_COLOR if link in links else GHOST_COLOR
                ghost.loadViewerGeometryObject(obj, pin.GeometryType.VISUAL, np.array(color))
            base = base_poses(
                0.0,
                self.robot.params.body_radius_m,
                self.robot.params.body_length_m,
                motion.offset_m,
            )
            ghost.display(self.robot.full_configuration(np.radians(pose_deg), base=base))

    def set_camera(self, view: str = "three_quarter") -> None:
        """Aim meshcat's camera at the robots from one of `CAMERA_VIEWS`."""
        p = self.robot.params
        offsets = np.array([m.offset_m for m in self.motions])
        target = offsets.mean(axis=0) + np.array([0.0, -0.45 * p.body_length_m, -0.01])
        spread = float(np.ptp(offsets[:, 0]))
        distance = 0.3 + 1.1 * spread
        direction = np.array(CAMERA_VIEWS[view])
        eye = direction / np.linalg.norm(direction) * distance
        # Orbit controls turn about the origin: shift the whole scene so the target sits there.
        self.viewer[ROOT].set_transform(_translation(-target))
        # The camera's own position is in three.js axes (x, z, -y) relative to its target.
        self.viewer["/Cameras/default/rotated/<object>"].set_property(
            "position", [float(eye[0]), float(eye[2]), float(-eye[1])]
        )

    # -------------------------------------------------------------- moving parts
    def _place(self, index: int, k: int, target: meshcat.Visualizer | None = None) -> None:
        """Put gait `index` at its sample k, on `target` (an animation frame) or the viewer."""
        motion = self.motions[index]
        viz = self.visualizers[index]
        live = viz.viewer
        if target is not None:
            viz.viewer = target
        try:
            viz.display(motion.configurations[k])
        finally:
            viz.viewer = live
        sink = target if target is not None else self.viewer
        p = self.robot.params
        tips = (motion.tip_world_m, motion.tip_world_right_m)
        for path, tip in zip(self._markers[index], tips, strict=True):
            # on the ground plane under the tip, just above it so that it is not hidden
            point = np.array([tip[k, 0], tip[k, 1], motion.offset_m[2] - p.body_radius_m + 1e-3])
            scale = 1.0 if motion.contact[k] else 1e-3
            if target is None:
                sink[path].set_transform(_translation(point, scale))
            else:
                sink[path].set_transform(_translation(point))
                sink[path].set_property("scale", "vector3", [scale, scale, scale])

    def show(self, t_s: float) -> None:
        """Show every gait at time `t_s` of its own cycle (s)."""
        for index, motion in enumerate(self.motions):
            self._place(index, motion.frame_at(t_s))

    def animation(self, speed: float = 1.0) -> meshcat.animation.Animation:
        """A meshcat `Animation` of one cycle of each gait, frame k = sample k.

        Args:
            speed: playback speed, > 0 (1 = real time).

        """
        from meshcat.animation import Animation

        rate = self.motions[0].sample_rate_hz
        anim = Animation(default_framerate=rate * speed)
        for index, motion in enumerate(self.motions):
            for k in range(len(motion.time_s)):
                frame = anim.at_frame(self.viewer, k)
                self._place(index, k, frame)
        return anim

    def play(
        self,
        speed: float = 1.0,
        once: bool = False,
        *,
        clock: Callable[[], float] = time.perf_counter,
        sleep: Callable[[float], None] = time.sleep,
    ) -> int:
        """Drive the viewer in real time (scaled by `speed`); loop unless `once`.

        Returns:
            The number of frames shown.

        """
        _check_speed(speed)
        sample_rate = max(m.sample_rate_hz for m in self.motions)
        frames = round(max(m.duration_s for m in self.motions) * sample_rate) + 1
        shown = 0
        start = clock()
        while True:
            for k in range(frames):
                wait = start + shown / (sample_rate * speed) - clock()
                if wait > 0:
                    sleep(wait)
                self.show(k / sample_rate)
                shown += 1
            if once:
                return shown


_FALLBACK_LINKS = {
    "arm_arm": ("forearm", "fingertip_link"),
    "in_body": ("forearm", "fingertip_link"),
    "self_collision": ("upper_arm", "forearm"),
    "limits": ("shoulder", "upper_arm", "forearm"),
}


def culled_poses(robot: Robot, cull: CullResult) -> list[tuple[int, np.ndarray, set[str]]]:
    """The poses a culling agent rejected and the links to colour red in them.

    For each culled via k (1..8): the rejected pose is the last kept pose plus the original
    delta k (deg). Its red links are those whose collision geometry Coal finds touching another
    link (Pinocchio's `computeCollisions` on the exact agent's geometry, forearms as capsules,
    SRDF pairs removed). Where nothing touches in the pose itself (a pose beyond the joint
    limits, a paper point-check agent, a collision only along the swept motion), the links the
    culling reason watches are coloured on both arms: the forearm and fingertip for "arm_arm" and
    "in_body" (the elbow and fingertip points), the upper arm and forearm for "self_collision"
    (the elbow), the whole arm for "limits" and for a swept collision.

    Args:
        robot: the robot.
        cull: the result of `gaitbounce.collision.cull.cull_genomes` for one genome.

    Returns:
        List of (via index 1..8, pose (3,) deg, set of link names).

    """
    import pinocchio as pin

    from gaitbounce.collision.cull import SWEPT_SUFFIX
    from gaitbounce.collision.exact import capsule_geometry_model

    original = cull.original[0]
    kept = cull.genomes[0]
    deltas = original[3:].reshape(-1, 3)
    kept_poses = np.cumsum(kept.reshape(-1, 3), axis=0)  # pose after each via, start first
    model = robot.model
    data = model.createData()
    geom = capsule_geometry_model(robot)
    geom_data = geom.createData()
    out = []
    for k in np.flatnonzero(cull.culled[0]):
        pose = kept_poses[k] + deltas[k]
        reason = str(cull.culled_by[0, k])
        links: set[str] = set()
        if not reason.endswith(SWEPT_SUFFIX):
            q = robot.full_configuration(np.radians(pose.astype(float)))
            pin.computeCollisions(model, data, geom, geom_data, q, False)
            for pair, result in zip(geom.collisionPairs, geom_data.collisionResults, strict=True):
                if result.isCollision():
                    for gid in (pair.first, pair.second):
                        links.add(geom.geometryObjects[gid].name.rsplit("_", 1)[0])
        if not links:
            parts = _FALLBACK_LINKS.get(
                reason.removesuffix(SWEPT_SUFFIX), _FALLBACK_LINKS["limits"]
            )
            if reason.endswith(SWEPT_SUFFIX):
                parts = _FALLBACK_LINKS["limits"]
            links = {f"{side}_{part}" for side in ("left", "right") for part in parts}
        out.append((int(k) + 1, pose, links))
    return out


# ------------------------------------------------------------------------- HTML export
class RecordingWindow:
    """Stands in for meshcat's `ViewerWindow` without a server: keeps the scene tree.

    `meshcat.Visualizer(window=RecordingWindow())` accepts the usual commands; `get_scene()`
    (called by `Visualizer.static_html()`) returns a self-contained HTML page that replays them.
    The page decodes the commands synchronously (the server's page uses asynchronous `fetch`
    of data URLs), so a script after them can seek the animation: `#t=SECONDS` in the URL.
    """

    web_url = None
    server_proc = None

    def __init__(self, speed: float = 1.0) -> None:
        from meshcat.servers.tree import SceneTree

        self.tree = SceneTree()
        self.speed = float(speed)

    def send(self, command: object) -> None:
        """Record one meshcat command, as `ZMQWebSocketBridge.handle_zmq` does."""
        import umsgpack
        from meshcat.servers.tree import SceneTree, find_node

        data = command.lower()  # type: ignore[attr-defined]
        kind = data["type"]
        path = [part for part in data["path"].split("/") if part]
        packed = umsgpack.packb(data)
        if kind == "set_transform":
            find_node(self.tree, path).transform = packed
        elif kind == "set_object":
            find_node(self.tree, path).object = packed
            find_node(self.tree, path).properties = []
        elif kind == "set_property":
            find_node(self.tree, path).properties.append(packed)
        elif kind == "set_animation":
            find_node(self.tree, path).animation = packed
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()
        else:
            raise ViewerError(f"a static HTML export cannot record meshcat command {kind!r}")

    def commands(self) -> list[bytes]:
        """The recorded commands in replay order (animations last)."""
        from meshcat.servers.tree import walk

        out, animations = [], []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
            if node.animation is not None:
                animations.append(node.animation)
        return out + animations

    def get_scene(self) -> str:
        """The self-contained HTML page (meshcat's `main.min.js` inlined)."""
        import meshcat

        script = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
        js = script.read_text(encoding="utf-8").replace("</script", "<\\/script")
        blobs = ",\n".join(f'"{base64.b64encode(c).decode("ascii")}"' for c in self.commands())
        return _HTML_TEMPLATE.format(mainminjs=js, commands=blobs, speed=repr(self.speed))


_HTML_TEMPLATE = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>gaitbounce: meshcat animation</title>
<style>body {{ margin: 0; }} #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
</style></head>
<body>
<div id="meshcat-pane"></div>
<script>
{mainminjs}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var gaitbounceSpeed = {speed};
var gaitbounceCommands = [
{commands}
];
function gaitbounceDecode(text) {{
  var raw = atob(text);
  var bytes = new Uint8Array(raw.length);
  for (var i = 0; i < raw.length; i++) bytes[i] = raw.charCodeAt(i);
  return bytes;
}}
gaitbounceCommands.forEach(function (c) {{
  viewer.handle_command_bytearray(gaitbounceDecode(c));
}});
function gaitbounceSeek() {{
  var match = /(?:^|[#&?])t=([0-9]*\\.?[0-9]+)/.exec(window.location.hash);
  if (match) {{
    viewer.animator.pause();
    viewer.animator.seek(parseFloat(match[1]) / gaitbounceSpeed);
    if (viewer.gui) viewer.gui.domElement.style.display = "none";
  }}
}}
gaitbounceSeek();
window.addEventListener("hashchange", gaitbounceSeek);
</script>
</body>
</html>
"""


def export_html(
    robot: Robot,
    motions: Sequence[GaitMotion],
    path: str | Path,
    speed: float = 1.0,
    view: str = "three_quarter",
) -> Path:
    """Write a self-contained HTML file that plays the gaits in a loop in any browser, offline.

    Built with meshcat's `Visualizer.static_html()` on a `RecordingWindow` (no server) and a
    meshcat `Animation`; the file inlines meshcat's JavaScript bundle and loads nothing from the
    network. `#t=SECONDS` after the file's URL freezes the animation at that gait time.

    Args:
        robot: the robot.
        motions: the gaits (`gait_motion`).
        path: the HTML file to write (atomically: temporary file + `os.replace`).
        speed: playback speed, > 0.
        view: initial camera direction, a key of `CAMERA_VIEWS`.

    Returns:
        The written path.

    Raises:
        ViewerError: bad speed or the file cannot be written.

    """
    import meshcat

    _check_speed(speed)
    window = RecordingWindow(speed=speed)
    viewer = meshcat.Visualizer(window=window)
    scene = GaitScene(robot, motions, viewer, view=view)
    viewer.set_animation(scene.animation(speed), play=True, repetitions=math.inf)
    html = viewer.static_html()
    path = Path(path)
    try:
        files.write_text(path, html)
    except OSError as err:
        raise ViewerError(f"cannot write {path}: {err}") from err
    return path


def _check_speed(speed: float) -> None:
    if isinstance(speed, bool) or not isinstance(speed, int | float):
        raise ViewerError(f"speed must be a number > 0, got {speed!r}")
    if not (math.isfinite(speed) and 0.0 < speed <= 100.0):
        raise ViewerError(f"speed must lie in (0, 100], got {speed!r}")


# ------------------------------------------------------------------------- live server
_SERVER_CODE = "from gaitbounce.viewer.scene import _serve_forever; _serve_forever()"


def _exit_with_parent() -> None:
    """Block until stdin, a pipe from the parent, reaches end-of-file; then end this process.

    The parent holds the pipe's other end and never writes to it: end-of-file comes when the
    parent closes it (`ViewerServer.close`) or dies in any way, even by SIGKILL, which no signal
    handler of the parent can catch.
    """
    try:
        while os.read(0, 4096):
            pass
    finally:
        os._exit(0)


def _serve_forever() -> None:
    """Child process: meshcat's ZMQ/websocket bridge with both sockets on 127.0.0.1 only."""
    import stat
    import threading

    import tornado.web
    from meshcat.servers import zmqserver

    if stat.S_ISFIFO(os.fstat(0).st_mode):  # started by serve_loopback: live as long as it
        threading.Thread(target=_exit_with_parent, daemon=True).start()

    class LoopbackApplication(tornado.web.Application):
        def listen(self, port: int, address: str = "", **kwargs: object) -> object:
            return super().listen(port, address="127.0.0.1", **kwargs)

    class LoopbackBridge(zmqserver.ZMQWebSocketBridge):
        def make_app(self) -> tornado.web.Application:
            return LoopbackApplication(
                [
                    (
                        r"/static/(.*)",
                        zmqserver.StaticFileHandlerNoCache,
                        {"path": zmqserver.VIEWER_ROOT, "default_filename": zmqserver.VIEWER_HTML},
                    ),
                    (r"/", zmqserver.WebSocketHandler, {"bridge": self}),
                ]
            )

    bridge = LoopbackBridge(host="127.0.0.1")
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    # nobody reads the pipe from here on: a full pipe must never block the server
    sys.stdout = open(os.devnull, "w")
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass


class ViewerServer:
    """A meshcat server in a child process bound to 127.0.0.1; close it with `close()`.

    Use as a context manager. The child runs in its own session, so a Ctrl-C in the terminal
    reaches only the parent, which then terminates it (SIGTERM, then SIGKILL after 3 s). The
    child also ends by itself when its stdin, a pipe from the parent, closes: when the parent
    dies without cleaning up (SIGKILL, a crash), the server does not outlive it.

    Attributes:
        process: the child `subprocess.Popen`.
        zmq_url: the ZMQ address commands go to (tcp://127.0.0.1:PORT).
        web_url: the page to open in a browser (http://127.0.0.1:PORT/static/).

    """

    def __init__(self, process: subprocess.Popen, zmq_url: str, web_url: str) -> None:
        self.process = process
        self.zmq_url = zmq_url
        self.web_url = web_url

    @property
    def pid(self) -> int:
        """Process id of the server."""
        return self.process.pid

    def visualizer(self) -> meshcat.Visualizer:
        """A `meshcat.Visualizer` connected to this server (it prints the URL)."""
        import meshcat

        return meshcat.Visualizer(zmq_url=self.zmq_url)

    def close(self) -> None:
        """Terminate the server and reap it; safe to call twice."""
        if self.process.stdin is not None:
            self.process.stdin.close()
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=3.0)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        for stream in (self.process.stdout, self.process.stderr):
            if stream is not None:
                stream.close()

    def __enter__(self) -> ViewerServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def serve_loopback(timeout_s: float = _SERVER_START_TIMEOUT_S) -> ViewerServer:
    """Start a meshcat server bound to 127.0.0.1 in a child process.

    Raises:
        ViewerError: the server did not report its URLs within `timeout_s` seconds.

    """
    process = subprocess.Popen(
        [sys.executable, "-u", "-c", _SERVER_CODE],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        stdin=subprocess.PIPE,  # never written: its end-of-file tells the child we are gone
        start_new_session=True,
    )
    server = ViewerServer(process, "", "")
    deadline = time.monotonic() + timeout_s
    urls: dict[str, str] = {}
    try:
        # Read the raw pipe (a buffered readline could hold the second line back from select).
        fd = process.stdout.fileno()
        pending = b""
        with selectors.DefaultSelector() as selector:
            selector.register(fd, selectors.EVENT_READ)
            while len(urls) < 2:
                remaining = deadline - time.monotonic()
                if remaining <= 0 or not selector.select(remaining):
                    raise ViewerError(f"the meshcat server did not start within {timeout_s:g} s")
                chunk = os.read(fd, 4096)
                if not chunk:
                    process.wait()
                    raise ViewerError(
                        f"the meshcat server exited with code {process.returncode} before "
                        "reporting its URL"
                    )
                pending += chunk
                *lines, pending = pending.split(b"\n")
                for line in lines:
                    key, _, value = line.decode("utf-8", "replace").strip().partition("=")
                    if key in ("zmq_url", "web_url"):
                        urls[key] = value
    except BaseException:
        server.close()
        raise
    server.zmq_url = urls["zmq_url"]
    server.web_url = urls["web_url"]
    return server
