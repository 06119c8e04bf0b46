"""The viewer's text overlay: which gait, on which soil, at what time, at what bounce angle.

One line per gait shown, e.g. ``swimming on LETE sand: t = 1.24 s, B = +5.31 deg`` (t the gait
time of the sample shown, s; B the gait bounce of Eq. 3/4 on that soil, deg). The same lines,
made here once, reach three outputs:

- the live meshcat view: `GaitScene.show` sends them as an `OverlayCommand` (a message type of
  our own) that gaitbounce's loopback bridge forwards to the browsers and replays to a browser
  that connects later; the page it serves (`overlay_page`) draws them in a box at the top left;
- the HTML export: every frame's lines are embedded and a script shows the lines of the frame
  meshcat's animation is at (`overlay_html`);
- the GIF export (`gaitbounce.viewer.gif`), drawn into each frame.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from gaitbounce.viewer.motion import GaitMotion

__all__ = [
    "OVERLAY_COMMAND",
    "OVERLAY_ID",
    "OverlayCommand",
    "overlay_html",
    "overlay_line",
    "overlay_page",
    "overlay_text",
]

OVERLAY_COMMAND = "gaitbounce_overlay"
"""Type of the overlay message (meshcat's own viewer ignores types it does not know)."""

OVERLAY_ID = "gaitbounce-overlay"
"""HTML id of the overlay box, in the live page and the exported file."""

_STYLE = (
    "position: absolute; top: 8px; left: 8px; z-index: 10; margin: 0; padding: 6px 9px; "
    "background: rgba(255, 255, 255, 0.85); color: #111; border-radius: 4px; "
    "font: 14px/1.35 monospace; white-space: pre; pointer-events: none;"
)


def _printable(text: str) -> str:
    return "".join(c if c.isprintable() else "?" for c in text)


def overlay_line(motion: GaitMotion, k: int) -> str:
    """The overlay line of `motion` at its sample `k`: gait, soil, time (s), bounce B (deg)."""
    t = float(motion.time_s[k])
    bounce = float(np.degrees(motion.bounce_rad[k])) + 0.0  # + 0.0: no "-0.00"
    return (
        f"{_printable(motion.gait.name)} on {_printable(motion.soil.name)}: "
        f"t = {t:.2f} s, B = {bounce:+.2f} deg"
    )


def overlay_text(motions: Sequence[GaitMotion], t_s: float) -> str:
    """The overlay at gait time `t_s` (s): one line per gait, each at its own sample."""
    return "\n".join(overlay_line(m, m.frame_at(t_s)) for m in motions)


class OverlayCommand:
    """A meshcat-style command carrying the overlay text (`meshcat.Visualizer.window.send`)."""

    def __init__(self, text: str) -> None:
        self.text = text

    def lower(self) -> dict[str, str]:
        """The message as meshcat's `ViewerWindow.send` packs it."""
        return {"type": OVERLAY_COMMAND, "path": "", "text": self.text}


# ------------------------------------------------------------------------- the live page
_LIVE_SCRIPT = """
<pre id="{id}" style="{style}"></pre>
<script>
(function () {{
  var box = document.getElementById("{id}");
  var handle = viewer.handle_command.bind(viewer);
  viewer.handle_command = function (cmd) {{
    if (cmd.type === "{command}") {{ box.textContent = cmd.text; return; }}
    handle(cmd);
  }};
}})();
</script>
"""


def overlay_page(index_html: str) -> str:
    """The viewer page of meshcat with the overlay box, whose text each overlay message replaces.

    The script goes right after the page creates `viewer` and before it connects, so that no
    message is missed.
    """
    anchor = "viewer.connect();"
    where = index_html.find("try {")
    if where < 0 or anchor not in index_html:
        where = index_html.find("</body>")
        return index_html[:where] + _live_block() + index_html[where:]
    # close the page's script, add ours, reopen it for the connect
    return index_html[:where] + "</script>" + _live_block() + "<script>" + index_html[where:]


def _live_block() -> str:
    return _LIVE_SCRIPT.format(id=OVERLAY_ID, style=_STYLE, command=OVERLAY_COMMAND)


# ------------------------------------------------------------------------- the HTML export
_EXPORT_SCRIPT = """
<pre id="{id}" style="{style}"></pre>
<script>
var gaitbounceOverlay = {overlay};
function gaitbounceOverlayUpdate() {{
  var box = document.getElementById("{id}");
  var actions = (viewer.animator && viewer.animator.actions) || [];
  var lines = gaitbounceOverlay.gaits.map(function (g) {{
    if (!g.action) {{
      var root = viewer.scene_tree.find(g.node.split("/").filter(Boolean)).object;
      g.action = actions.find(function (a) {{ return a.getRoot() === root; }});
    }}
    var clock = g.action ? g.action.time : 0;
    var k = Math.floor(clock * gaitbounceOverlay.rate + 1e-3);  // clip times are float32
    return g.lines[Math.max(0, Math.min(k, g.lines.length - 1))];
  }});
  var text = lines.join("\\n");
  if (box.textContent !== text) box.textContent = text;
}}
function gaitbounceOverlayLoop() {{
  gaitbounceOverlayUpdate();
  window.requestAnimationFrame(gaitbounceOverlayLoop);
}}
</script>
"""


def overlay_html(motions: Sequence[GaitMotion], nodes: Sequence[str], frame_rate: float) -> str:
    """The exported page's overlay box and the script that shows the lines of the frame shown.

    `gaitbounceOverlayUpdate()` reads each gait's clip time from meshcat's animator;
    `gaitbounceOverlayLoop()` keeps the box current while the animation plays.

    Args:
        motions: the gaits shown.
        nodes: per gait, a meshcat path animated every frame, whose clip's time is that gait's
            animation clock.
        frame_rate: the animation's frames per second (sample rate x playback speed).

    """
    data = {
        "rate": frame_rate,
        "gaits": [
            {"node": node, "lines": [overlay_line(m, k) for k in range(len(m.time_s))]}
            for m, node in zip(motions, nodes, strict=True)
        ],
    }
    text = json.dumps(data).replace("</", "<\\/")
    return _EXPORT_SCRIPT.format(id=OVERLAY_ID, style=_STYLE, overlay=text)
