"""The viewer's HTML export: the meshcat scene and animation in one self-contained file.

`export_html()` records the scene of `gaitbounce.viewer.scene.GaitScene` and a meshcat
`Animation` without any server (a `RecordingWindow` keeps the scene tree as the server would)
and writes one HTML file (meshcat's bundled `main.min.js` inlined, no external URL). Opening it
plays the animation in a loop, with the overlay of `gaitbounce.viewer.overlay` following it; a
fragment `#t=SECONDS` (gait time) freezes it at that instant, which the browser test and the
README screenshot use.
"""

from __future__ import annotations

import base64
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from gaitbounce.errors import ViewerError
from gaitbounce.files import write_or_raise
from gaitbounce.viewer.motion import GaitMotion
from gaitbounce.viewer.overlay import OVERLAY_COMMAND, overlay_html
from gaitbounce.viewer.scene import GaitScene, check_speed

if TYPE_CHECKING:
    from gaitbounce.model.robot import Robot

__all__ = ["RecordingWindow", "export_html"]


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
        self.overlay = ""
        self.overlay_block = ""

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
        elif kind == OVERLAY_COMMAND:
            self.overlay = str(data["text"])  # the page draws its own overlay per frame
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
        return _HTML_TEMPLATE.format(
            mainminjs=js, commands=blobs, speed=repr(self.speed), overlay=self.overlay_block
        )


_HTML_TEMPLATE = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>gaitbounce: meshcat animation</title>
<style>body {{ margin: 0; }} #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
</style></head>
<body>
<div id="meshcat-pane"></div>
{overlay}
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
  gaitbounceOverlayUpdate();
}}
gaitbounceSeek();
gaitbounceOverlayLoop();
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
    network. `#t=SECONDS` after the file's URL freezes the animation at that gait time. A box
    at the top left names each gait and its soil and gives the time and bounce angle of the
    frame shown (`gaitbounce.viewer.overlay`).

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

    check_speed(speed)
    window = RecordingWindow(speed=speed)
    viewer = meshcat.Visualizer(window=window)
    scene = GaitScene(robot, motions, viewer, view=view)
    viewer.set_animation(scene.animation(speed), play=True, repetitions=math.inf)
    frame_rate = motions[0].sample_rate_hz * speed  # as `GaitScene.animation`
    window.overlay_block = overlay_html(scene.motions, scene.clock_nodes, frame_rate)
    html = viewer.static_html()
    return write_or_raise(path, html, ViewerError)
