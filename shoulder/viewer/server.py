"""The live viewer: a meshcat server in a child process that never outlives this one, and :func:`view`.

:func:`view` starts meshcat's server (or uses the one at ``zmq_url``), sends the scene's commands
(:func:`~shoulder.viewer.protocol.scene_commands`: objects and one animation that the page plays;
scrub it in *Open Controls → Animations*) and returns a :class:`Viewer`. The server watches its
parent and stops by itself within 0.2 s if the parent dies, even by SIGKILL; ``Viewer.close()``,
leaving a ``with`` block, an error while the scene is sent, and interpreter exit stop it too.
"""

from __future__ import annotations

import atexit
import os
import subprocess
import sys
import weakref

from shoulder.viewer.colours import PRESSURE_MAX_MPA
from shoulder.viewer.html import page
from shoulder.viewer.protocol import (
    DEFAULT_VIEW,
    Layout,
    pack,
    require_meshcat,
    scene_commands,
    scene_paths,
)
from shoulder.viewer.scene import scenes_of

_SERVER = r"""
import os, sys, warnings
warnings.simplefilter("ignore")
import tornado.ioloop
from meshcat.servers.zmqserver import ZMQWebSocketBridge
parent = int(sys.argv[1])
bridge = ZMQWebSocketBridge(zmq_url=sys.argv[2] if len(sys.argv) > 2 else None)
print("zmq_url=" + bridge.zmq_url, flush=True)
print("web_url=" + bridge.web_url, flush=True)
def watch():  # never outlive the process that started us, even if it was killed
    if os.getppid() != parent:
        bridge.ioloop.stop()
tornado.ioloop.PeriodicCallback(watch, 200).start()
bridge.run()
"""

_OPEN_VIEWERS: "weakref.WeakSet[Viewer]" = weakref.WeakSet()


def _start_server() -> tuple[subprocess.Popen, str, str]:
    proc = subprocess.Popen(
        [sys.executable, "-u", "-c", _SERVER, str(os.getpid())],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        stdin=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        urls = {}
        while len(urls) < 2:
            line = proc.stdout.readline().decode().strip()
            if not line:
                raise RuntimeError(f"the meshcat server exited before it started (exit code {proc.poll()}); is meshcat installed?")
            key, _, value = line.partition("=")
            urls[key] = value
    except BaseException:
        _stop(proc)
        raise
    return proc, urls["zmq_url"], urls["web_url"]


def _stop(proc: subprocess.Popen | None) -> None:
    if proc is None or proc.poll() is not None:
        if proc is not None and proc.stdout:
            proc.stdout.close()
        return
    proc.kill()
    proc.wait()
    if proc.stdout:
        proc.stdout.close()


class Viewer:
    """A live meshcat scene of one or more results; close it (or use ``with``) to stop its server.

    ``url`` is the page to open; ``paths`` the meshcat path of every object by role; ``scenes`` the
    :class:`SceneFrames` drawn. The server, if this viewer started it, stops on :meth:`close`, at the
    interpreter's exit, and by itself if this process dies.
    """

    def __init__(self, scenes, commands, *, zmq_url=None, layout=Layout.TOGGLE):
        import zmq

        self.scenes, self.layout, self._commands = scenes, layout, commands
        self._proc = None
        self._socket = None
        try:
            if zmq_url is None:
                self._proc, self.zmq_url, self.url = _start_server()
            else:
                self.zmq_url, self.url = zmq_url, None
            self._socket = zmq.Context.instance().socket(zmq.REQ)
            self._socket.setsockopt(zmq.LINGER, 0)
            self._socket.setsockopt(zmq.RCVTIMEO, 30_000)
            self._socket.connect(self.zmq_url)
            if self.url is None:
                self._socket.send(b"url")
                self.url = self._socket.recv().decode()
            for c in commands:
                self._send(c)
        except BaseException:
            self.close()
            raise
        _OPEN_VIEWERS.add(self)

    @property
    def server_pid(self) -> int | None:
        """Process id of the server this viewer started (None when it connected to another one)."""
        return None if self._proc is None else self._proc.pid

    @property
    def paths(self) -> dict:
        out = {}
        for sc in self.scenes:
            out.update({f"{sc.label}/{k}": v for k, v in scene_paths(sc).items()})
        return out

    @property
    def n_frames(self) -> int:
        return max(sc.n_frames for sc in self.scenes)

    def _send(self, command: dict) -> None:
        self._socket.send_multipart([command["type"].encode(), command["path"].encode(), pack(command)])
        reply = self._socket.recv()
        if reply != b"ok":
            raise RuntimeError(f"the meshcat server refused a {command['type']} command on {command['path']}: {reply.decode()}")

    def static_html(self) -> str:
        """The server's own self-contained page of the scene."""
        self._socket.send(b"get_scene")
        return self._socket.recv().decode()

    def html(self) -> str:
        """The offline page of these scenes, as :func:`~shoulder.viewer.html.to_html` writes it."""
        return page(self.scenes)

    def jupyter_cell(self, height: int = 500):
        """The live viewer in a notebook cell (an iframe on the server's page)."""
        from IPython.display import HTML

        return HTML(f'<div style="height: {height}px; width: 100%;"><iframe src="{self.url}" style="width: 100%; height: 100%; border: none"></iframe></div>')

    def open(self) -> "Viewer":
        import webbrowser

        webbrowser.open(self.url, new=2)
        return self

    @property
    def closed(self) -> bool:
        return self._socket is None and (self._proc is None or self._proc.poll() is not None)

    def close(self) -> None:
        """Disconnect and stop the server this viewer started. Safe to call twice."""
        if self._socket is not None:
            self._socket.close(linger=0)
            self._socket = None
        _stop(self._proc)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

    def __repr__(self):
        state = "closed" if self.closed else self.url
        return f"<shoulder.viewer.Viewer of {', '.join(s.label for s in self.scenes)}: {state}>"


@atexit.register
def _close_all() -> None:
    for v in list(_OPEN_VIEWERS):
        v.close()


def view(
    model,
    results,
    *,
    compare=None,
    magnification: float = 10.0,
    open_browser: bool = False,
    zmq_url: str | None = None,
    layout: Layout = Layout.TOGGLE,
    force_scale_m_per_N: float = 4e-4,
    max_frames: int | None = 120,
    offset_m: float = 1.1,
    pressure: bool = False,
    pressure_max_MPa: float = PRESSURE_MAX_MPA,
    view: str = DEFAULT_VIEW,
) -> Viewer:
    """Open a meshcat scene of the motion and load its animation (scrub it in the page's Animations panel).

    Parameters
    ----------
    model : shoulder.Model
    results : shoulder.loadsharing.Results
    compare : Results or sequence of Results, optional
        Other results (e.g. the other GH law) at the same place, hidden, to toggle in the scene tree
        (``Layout.TOGGLE``, the default), or beside the first, ``offset_m`` apart laterally
        (``Layout.SIDE_BY_SIDE``).
    magnification : float
        Factor on the head centre's translation in the glenoid inset (default ×10).
    open_browser : bool
        Open the page in the default browser.
    zmq_url : str, optional
        Use a running meshcat server instead of starting one (which the viewer then does not stop).
    force_scale_m_per_N : float
        Length of the GH force arrow per newton.
    max_frames : int or None
        Animate at most this many frames of the motion, spread evenly (None: all).
    pressure : bool
        Draw the glenoid's contact pressure (tiles coloured per frame), the centroid's path and the
        current centroid (off by default; see :class:`PressureFrames`).
    pressure_max_MPa : float
        Top (red) of the fixed pressure colour scale (default 10 MPa).
    view : str
        Where the camera starts, one of :data:`~shoulder.viewer.protocol.VIEWS_M` (default
        ``"posterolateral"``).

    Returns
    -------
    Viewer
        Close it (or use it in a ``with`` block) to stop the server; it stops at exit anyway.
    """
    require_meshcat()
    scenes = scenes_of(model, results, compare, magnification=magnification, force_scale_m_per_N=force_scale_m_per_N, max_frames=max_frames, pressure=pressure, pressure_max_MPa=pressure_max_MPa)
    commands = scene_commands(scenes, layout=layout, offset_m=offset_m, view=view)
    viewer = Viewer(scenes, commands, zmq_url=zmq_url, layout=layout)
    if open_browser:
        viewer.open()
    return viewer
