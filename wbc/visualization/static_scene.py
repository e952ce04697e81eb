"""StaticScene: a meshcat window that needs no server and writes one HTML file.

``meshcat.Visualizer()`` starts a zmq server process and asks it for the page
(``static_html``). This class stands in for meshcat's ``ViewerWindow``: it keeps
the same scene tree the server would keep (last object, transform and
properties per path, the animation) and renders it into a self-contained page:
the viewer's JavaScript inlined and every command embedded as base64 msgpack,
replayed in order when the page loads. No process, no socket, no network.

Use it as ``meshcat.Visualizer(window=StaticScene())``.
"""

from __future__ import annotations

import base64
import os
import warnings
from types import ModuleType
from typing import Any

_PAGE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<script>
{viewer_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var wbc_commands = [
{commands}
];
for (const encoded of wbc_commands) {{
  const raw = atob(encoded);
  const bytes = new Uint8Array(raw.length);
  for (let i = 0; i < raw.length; i++) {{ bytes[i] = raw.charCodeAt(i); }}
  viewer.handle_command_bytearray(bytes);
}}
</script>
</body>
</html>
"""


def import_meshcat() -> ModuleType:
    """Import meshcat, silencing the DeprecationWarning its zmq server module emits."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=DeprecationWarning, module="zmq")
        warnings.filterwarnings("ignore", message=".*zmq.eventloop.ioloop.*")
        import meshcat
    return meshcat


class _Node(dict):  # type: ignore[type-arg]
    """A scene-tree node: children by name, plus what was set on this path."""

    def __init__(self) -> None:
        super().__init__()
        self.object: bytes | None = None
        self.transform: bytes | None = None
        self.properties: list[bytes] = []
        self.animation: bytes | None = None

    def find(self, path: list[str]) -> _Node:
        node = self
        for name in path:
            node = node.setdefault(name, _Node())
        return node

    def walk(self) -> Any:
        yield self
        for child in self.values():
            yield from child.walk()


class StaticScene:
    """A meshcat window that records the scene instead of sending it.

    Commands go into a scene tree with the zmq server's rules (``set_object``
    replaces a node's object and clears its properties, ``delete`` drops a
    subtree); :meth:`get_scene` (called by ``Visualizer.static_html()``)
    returns the page.

    Args:
        title: Page title.
    """

    def __init__(self, title: str = "wbc playback") -> None:
        self.tree = _Node()
        self.title = title
        self.zmq_url = ""
        self.web_url = ""

    def send(self, command: Any) -> None:
        """Record one meshcat command (an object with a ``lower()`` method)."""
        import umsgpack

        data = command.lower()
        # float32 (1 µm at 10 m, 1e-7 rad) halves the page; numpy arrays such
        # as mesh vertices are packed as they are
        packed = umsgpack.packb(data, force_float_precision="single")
        kind = data["type"]
        path = [p for p in str(data.get("path", "")).split("/") if p]
        if kind == "set_animation":
            self.tree.animation = packed
        elif kind == "set_object":
            node = self.tree.find(path)
            node.object = packed
            node.properties = []
        elif kind == "set_transform":
            self.tree.find(path).transform = packed
        elif kind == "set_property":
            self.tree.find(path).properties.append(packed)
        elif kind == "delete":
            if path:
                self.tree.find(path[:-1]).pop(path[-1], None)
            else:
                self.tree = _Node()

    def commands(self) -> list[bytes]:
        """The recorded scene as msgpack commands, in the order they replay.

        Per node, depth first: object, properties, transform; the animation
        comes last, once every object it moves exists.
        """
        out: list[bytes] = []
        animations: list[bytes] = []
        for node in self.tree.walk():
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
            if node.animation is not None:
                animations.append(node.animation)
        return out + animations

    def get_scene(self) -> str:
        """The self-contained HTML page of the recorded scene."""
        meshcat = import_meshcat()
        viewer_js_path = os.path.join(
            os.path.dirname(str(meshcat.__file__)), "viewer", "dist", "main.min.js"
        )
        with open(viewer_js_path, encoding="utf-8") as stream:
            viewer_js = stream.read()
        commands = ",\n".join(
            f'"{base64.b64encode(c).decode("ascii")}"' for c in self.commands()
        )
        return _PAGE.format(title=self.title, viewer_js=viewer_js, commands=commands)

    def connect_zmq(self) -> None:
        """Nothing to connect: there is no server."""

    def close(self) -> None:
        """Nothing to close: there is no server."""
