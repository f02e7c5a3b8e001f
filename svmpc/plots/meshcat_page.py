"""One self-contained HTML page that replays meshcat commands, with no server and no network.

meshcat's viewer (its JavaScript, three.js inside, shipped in the ``meshcat``
Python package) takes commands as msgpack byte arrays through
``viewer.handle_command_bytearray``; its own static export asks a running zmq
server for them.  Here the commands are packed in Python (msgpack, then base64,
one line each) into an inert ``<script>`` block beside the inlined viewer, and
fed to the viewer in order when the page loads.  The controls open at once (the
"Animations" folder plays, pauses and scrubs a clip); ``page.html#t=0.3`` opens
the clip paused at 0.3 s.  :func:`read_page_commands`
unpacks them again (for tests and for tools that inspect a replay).
"""

from __future__ import annotations

import base64
import html
import re
from pathlib import Path
from typing import Any, Iterable, Mapping

import umsgpack

from svmpc.atomic_files import write_text_atomic
from svmpc.errors import ArtifactError, ConfigError

COMMANDS_ELEMENT_ID = "svmpc-meshcat-commands"
_COMMANDS_BLOCK = re.compile(
    r'<script type="application/x-meshcat-commands" id="' + COMMANDS_ELEMENT_ID + r'">\s*(.*?)\s*</script>', re.S)


def viewer_javascript() -> str:
    """The minified meshcat viewer (three.js inside) that the ``meshcat`` package ships."""
    try:
        import meshcat
    except ImportError:
        raise ConfigError("a 3-D replay needs the 'meshcat' package (pip install meshcat==0.3.2)") from None
    path = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
    if not path.is_file():
        raise ConfigError(f"the meshcat viewer script is missing from the installed package ({path})")
    script = path.read_text(encoding="utf-8")
    if "</script" in script.lower():  # it could not be inlined safely
        raise ConfigError(f"the meshcat viewer script {path} cannot be inlined in a page")
    return script


def pack_command(command: Mapping[str, Any]) -> str:
    """One lowered meshcat command (a dict as ``SetObject(...).lower()`` returns) as one base64 line."""
    return base64.b64encode(umsgpack.packb(dict(command))).decode("ascii")


def page_html(commands: Iterable[Mapping[str, Any]], title: str, caption: str = "") -> str:
    """The page: the inlined viewer, the packed commands and a title box over the 3-D pane."""
    lines = "\n".join(pack_command(command) for command in commands)
    heading = html.escape(title)
    note = f"<div class=\"svmpc-caption\">{html.escape(caption)}</div>" if caption else ""
    return f"""<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{heading}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#svmpc-title {{ position: absolute; left: 10px; top: 8px; font: 14px sans-serif; color: #222;
  background: rgba(255, 255, 255, 0.75); padding: 4px 8px; border-radius: 4px; pointer-events: none; }}
.svmpc-caption {{ font-size: 12px; color: #444; margin-top: 2px; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="svmpc-title">{heading}{note}</div>
<script>
{viewer_javascript()}
</script>
<script type="application/x-meshcat-commands" id="{COMMANDS_ELEMENT_ID}">
{lines}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {{
  var text = document.getElementById("{COMMANDS_ELEMENT_ID}").textContent.trim();
  var lines = text.length ? text.split(/\\s+/) : [];
  for (var n = 0; n < lines.length; n++) {{
    var raw = atob(lines[n]);
    var bytes = new Uint8Array(raw.length);
    for (var i = 0; i < raw.length; i++) {{ bytes[i] = raw.charCodeAt(i); }}
    viewer.handle_command_bytearray(bytes);
  }}
  viewer.gui.open();
  var start = /[#&]t=([0-9]*\\.?[0-9]+)/.exec(window.location.hash);  // page.html#t=0.3: paused at 0.3 s
  if (start && viewer.animator.actions.length) {{
    viewer.animator.pause();
    viewer.animator.seek(parseFloat(start[1]));
    viewer.animator.display_progress(parseFloat(start[1]));
  }}
}})();
</script>
</body>
</html>
"""


def write_page(path: str | Path, commands: Iterable[Mapping[str, Any]], title: str, caption: str = "") -> Path:
    """Write :func:`page_html` to ``path`` atomically; return the path."""
    return write_text_atomic(Path(path), page_html(commands, title, caption))


def read_page_commands(path: str | Path) -> list[dict[str, Any]]:
    """The meshcat commands a page written by :func:`write_page` holds, in order, unpacked."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ArtifactError(f"cannot read replay page {path}: {exc}") from None
    match = _COMMANDS_BLOCK.search(text)
    if match is None:
        raise ArtifactError(f"{path} holds no meshcat command block")
    body = match.group(1).strip()
    try:
        return [umsgpack.unpackb(base64.b64decode(line, validate=True)) for line in body.split()] if body else []
    except (ValueError, umsgpack.UnpackException) as exc:
        raise ArtifactError(f"{path}: a meshcat command does not decode ({exc})") from None
