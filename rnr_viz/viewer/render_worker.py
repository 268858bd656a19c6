"""Render workers (nerfview pattern, style anchor A8): model renders run off the GUI and loop threads.

:class:`LatestJobWorker` is a thread that runs the most recent job submitted to it (older pending jobs are dropped),
used for the map rendering at the agent's pose. :class:`ClientViewWorker` is one thread per browser: it watches the
client's camera, renders with the injected ``render_fn(camera, height)`` at ``low_height`` while the camera moves
and at ``full_height`` once it has rested ``rest_s`` seconds. Errors are logged and reported through ``on_error``,
never raised into viser.
"""

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

from rnr_viz.viewer.camera import CameraState

LOG = logging.getLogger(__name__)


class LatestJobWorker:
    """Runs submitted callables on one daemon thread, always the newest (see module docstring)."""

    def __init__(self, name: str, on_error: Callable[[Exception], None] | None = None) -> None:
        self._cv = threading.Condition()
        self._job: Callable[[], Any] | None = None
        self._stop = False
        self._busy = False
        self.on_error = on_error
        self.jobs_run = 0
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def submit(self, job: Callable[[], Any]) -> None:
        with self._cv:
            self._job = job
            self._cv.notify()

    def idle(self, timeout_s: float = 10.0) -> bool:
        """Wait until no job is pending or running (tests and benchmarks)."""
        deadline = time.monotonic() + timeout_s
        with self._cv:
            while (self._job is not None or self._busy) and time.monotonic() < deadline:
                self._cv.wait(0.02)
            return self._job is None and not self._busy

    def stop(self) -> None:
        with self._cv:
            self._stop = True
            self._cv.notify_all()
        self._thread.join(timeout=5.0)

    def _run(self) -> None:
        while True:
            with self._cv:
                while self._job is None and not self._stop:
                    self._cv.wait()
                if self._stop:
                    return
                job, self._job, self._busy = self._job, None, True
            try:
                job()
                self.jobs_run += 1
            except Exception as e:  # noqa: BLE001 - a render error must not kill the worker
                LOG.exception("render job failed")
                if self.on_error is not None:
                    self.on_error(e)
            finally:
                with self._cv:
                    self._busy = False
                    self._cv.notify_all()


class ClientViewWorker:
    """Per-browser novel-view renderer (see module docstring).

    Args:
        get_camera: returns the client's current :class:`CameraState` (None while unknown).
        render_fn: ``render_fn(camera, height)`` renders and shows the views; called on this worker's thread.
        enabled: returns whether novel views are switched on.
        low_height: rows of the preview render while the camera moves.
        full_height: rows of the render once the camera rests.
        rest_s: seconds without camera change before the full render.
        poll_s: camera polling period, seconds.
    """

    def __init__(self, get_camera: Callable[[], CameraState | None], render_fn: Callable[[CameraState, int], None],
                 enabled: Callable[[], bool], low_height: int = 32, full_height: int = 128, rest_s: float = 0.35,
                 poll_s: float = 0.05, on_error: Callable[[Exception], None] | None = None) -> None:
        self.get_camera, self.render_fn, self.enabled = get_camera, render_fn, enabled
        self.low_height, self.full_height, self.rest_s, self.poll_s = low_height, full_height, rest_s, poll_s
        self.on_error = on_error
        self.renders: list[int] = []
        """Heights rendered so far (tests read it)."""
        self._stop = threading.Event()
        self._dirty = threading.Event()
        self._thread = threading.Thread(target=self._run, name="novel-view", daemon=True)
        self._thread.start()

    def invalidate(self) -> None:
        """Re-render even if the camera did not move (the map changed)."""
        self._dirty.set()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)

    def _run(self) -> None:
        last_cam: CameraState | None = None
        last_move = time.monotonic()
        full_done = False
        while not self._stop.wait(self.poll_s):
            try:
                if not self.enabled():
                    continue
                cam = self.get_camera()
                if cam is None:
                    continue
                now = time.monotonic()
                if not cam.same_view(last_cam):
                    last_cam, last_move, full_done = cam, now, False
                    self._render(cam, self.low_height)
                elif self._dirty.is_set() or (not full_done and now - last_move >= self.rest_s):
                    self._dirty.clear()
                    full_done = True
                    self._render(cam, self.full_height)
            except Exception as e:  # noqa: BLE001 - never let a browser's render kill the server
                LOG.exception("novel view render failed")
                if self.on_error is not None:
                    self.on_error(e)
                self._stop.wait(1.0)

    def _render(self, cam: CameraState, height: int) -> None:
        self.render_fn(cam, height)
        self.renders.append(height)
