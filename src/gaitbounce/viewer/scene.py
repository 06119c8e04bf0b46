"""The meshcat scene of one or more gaits, drawn through Pinocchio's `MeshcatVisualizer`.

The scene: the robot's visual geometry (its collision geometry is loaded too, hidden, and can be
switched on in meshcat's controls); a ground slab at z = -r coloured by the soil (`soil_color`);
the left and right fingertip paths in the world frame, red where the tip is in contact (alpha of
Eq. 6) and blue in the air, with touch-down (green) and lift-off (orange) marks; a red disc under
each fingertip while it is in contact. With culling, each via a culling agent removes is shown as
a translucent ghost of the robot in the rejected pose with the colliding links in red; the
animation plays the gait as culled (the gait the GA scores). Each gait's name floats above its
robot when several are shown side by side (`--compare`), so that they are told apart.

One scene description (`GaitScene`) serves two outputs: a live meshcat server
(`gaitbounce.viewer.server`, `GaitScene.play`) and a self-contained HTML file
(`gaitbounce.viewer.html.export_html`). Both carry the text overlay of
`gaitbounce.viewer.overlay` (gait, soil, time, bounce angle).
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from gaitbounce.errors import ViewerError, unknown_text
from gaitbounce.viewer.motion import GaitMotion, base_poses
from gaitbounce.viewer.overlay import OverlayCommand, overlay_text

if TYPE_CHECKING:
    import meshcat
    from numpy.typing import ArrayLike

    from gaitbounce.collision.cull import CullResult
    from gaitbounce.model.gait import Gait
    from gaitbounce.model.robot import Robot
    from gaitbounce.model.soils import Soil

__all__ = [
    "CAMERA_VIEWS",
    "COMPARE_SPACING_M",
    "MAX_PLAYBACK_SPEED",
    "ROOT",
    "GaitScene",
    "check_speed",
    "culled_poses",
    "soil_color",
]

ROOT = "gaitbounce"
"""Name of the meshcat node under which every gait is drawn."""

MAX_PLAYBACK_SPEED = 100.0
"""Fastest playback, times real time (`check_speed`)."""

COMPARE_SPACING_M = 0.35
"""Lateral (x) distance between gaits shown side by side, m."""

LABEL_SIZE_M = 0.25
"""Side of the square that carries a gait's name above its robot, m (the text spans its middle)."""
LABEL_FONT_PX = 48
"""Font size of that name on meshcat's 256 px text canvas (shrunk to fit a long name)."""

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

CAMERA_VIEWS = {
    "three_quarter": (-0.75, 0.85, 0.55),
    "side": (-1.0, 0.0, 0.12),
    "front": (0.0, 1.0, 0.3),
    "top": (-0.05, 0.0, 1.0),
}
"""Camera directions (world frame, from the target towards the eye): front left, left side..."""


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


# ------------------------------------------------------------------------- the scene
def _hex(rgb: Sequence[float]) -> int:
    return (int(rgb[0] * 255) << 16) + (int(rgb[1] * 255) << 8) + int(rgb[2] * 255)


def _node_name(index: int, gait: Gait) -> str:
    safe = re.sub(r"[^A-Za-z0-9_-]", "_", gait.name) or "gait"
    return f"{ROOT}/{index}_{safe}"


def _translation(point: ArrayLike, scale: float = 1.0) -> np.ndarray:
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
            raise ViewerError(unknown_text("camera view", [view], CAMERA_VIEWS))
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
            if len(self.motions) > 1:  # one gait alone: the overlay names it
                self._draw_label(node, motion)
            self._draw_paths(node, motion)
            self._markers.append(self._draw_markers(node))
            if motion.cull is not None:
                self._draw_culled(node, motion, motion.cull)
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

    def _draw_label(self, node: str, motion: GaitMotion) -> None:
        """The gait's name on a transparent square above its robot, facing the default camera.

        meshcat's viewer draws the text onto a canvas (its "_text" texture).
        """
        import meshcat.geometry as mg

        name = "".join(c if c.isprintable() else "?" for c in motion.gait.name)
        text = mg.GenericTexture(
            {"type": "_text", "text": name, "font_size": LABEL_FONT_PX, "font_face": "sans-serif"}
        )
        material = mg.MeshBasicMaterial(map=text, transparent=True, side=0)  # front face only
        size = LABEL_SIZE_M
        self.viewer[f"{node}/label"].set_object(mg.Box((size, 1e-3, size)), material)
        p = self.robot.params
        place = np.diag([-1.0, 1.0, -1.0, 1.0])  # half a turn about y: the text reads upright
        place[:3, 3] = motion.offset_m + np.array([0.0, -0.5 * p.body_length_m, 0.09])
        self.viewer[f"{node}/label"].set_transform(place)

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

    def _draw_culled(self, node: str, motion: GaitMotion, cull: CullResult) -> None:
        import pinocchio as pin
        from pinocchio.visualize import MeshcatVisualizer

        for via, pose_deg, links in culled_poses(self.robot, cull):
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

    @property
    def clock_nodes(self) -> list[str]:
        """Per gait, the full meshcat path of a node animated every frame (its contact marker)."""
        return [self.viewer[markers[0]].path.lower() for markers in self._markers]

    def show(self, t_s: float) -> None:
        """Show every gait at time `t_s` of its own cycle (s), and the overlay's lines for it."""
        for index, motion in enumerate(self.motions):
            self._place(index, motion.frame_at(t_s))
        self.viewer.window.send(OverlayCommand(overlay_text(self.motions, t_s)))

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
        check_speed(speed)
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

    For each culled via k (1..8): the pose tested when it was rejected
    (`CullResult.rejected_poses`: the last kept pose at that moment plus delta k, or, for a via
    dropped because the return to the start collided, its pose). Its red links are those whose
    collision geometry Coal finds touching another link (Pinocchio's `computeCollisions` on the
    exact agent's geometry, forearms as capsules, SRDF pairs removed). Where nothing touches in
    the pose itself (a pose beyond the joint limits, a paper point-check agent, a collision only
    along the swept motion or the return to the start), the links the culling reason watches
    are coloured on both arms: the forearm and fingertip for "arm_arm" and "in_body" (the elbow
    and fingertip points), the upper arm and forearm for "self_collision" (the elbow), the whole
    arm for "limits" and for a motion's collision.

    Args:
        robot: the robot.
        cull: the result of `gaitbounce.collision.cull.cull_genomes` for one genome.

    Returns:
        List of (via index 1..8, pose (3,) deg, set of link names).

    """
    import pinocchio as pin

    from gaitbounce.collision.cull import RETURN_SUFFIX, SWEPT_SUFFIX
    from gaitbounce.collision.exact import capsule_geometry_model

    model = robot.model
    data = model.createData()
    geom = capsule_geometry_model(robot)
    geom_data = geom.createData()
    out = []
    for k in np.flatnonzero(cull.culled[0]):
        pose = cull.rejected_poses[0, k]
        reason = str(cull.culled_by[0, k])
        links: set[str] = set()
        moving = reason.endswith((SWEPT_SUFFIX, RETURN_SUFFIX))  # the motion, not the pose
        if not moving:
            q = robot.full_configuration(np.radians(pose.astype(float)))
            pin.computeCollisions(model, data, geom, geom_data, q, False)
            for pair, result in zip(geom.collisionPairs, geom_data.collisionResults, strict=True):
                if result.isCollision():
                    for gid in (pair.first, pair.second):
                        links.add(geom.geometryObjects[gid].name.rsplit("_", 1)[0])
        if not links:
            parts = _FALLBACK_LINKS.get(reason, _FALLBACK_LINKS["limits"])
            if moving:
                parts = _FALLBACK_LINKS["limits"]
            links = {f"{side}_{part}" for side in ("left", "right") for part in parts}
        out.append((int(k) + 1, pose, links))
    return out


def check_speed(speed: float) -> None:
    """Raise `ViewerError` unless `speed` (playback speed, x real time) lies in (0, 100]."""
    if isinstance(speed, bool) or not isinstance(speed, int | float):
        raise ViewerError(f"speed must be a number > 0, got {speed!r}")
    if not (math.isfinite(speed) and 0.0 < speed <= MAX_PLAYBACK_SPEED):
        raise ViewerError(f"speed must lie in (0, {MAX_PLAYBACK_SPEED:g}], got {speed!r}")
