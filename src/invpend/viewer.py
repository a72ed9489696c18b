"""MuJoCo's interactive viewer on a plant file's model, the controller in the loop (``invpend view``).

:func:`view` opens ``mujoco.viewer.launch_passive`` on the model the loop
itself steps — built from the plant file, not the XML's placeholders — and
runs a scenario's controller (and estimator) at its control rate, paced to
the wall clock. Between ``mj_step`` calls, every :data:`~invpend.sim.BETWEEN_SECONDS`
of simulated time, the viewer is synchronised: the picture follows the
physics, and a perturbation made with the mouse (double-click a body, then
Ctrl + right-drag to push it) arrives in ``data.xfrc_applied``, which the
loop leaves alone, so the controller answers it. The end stops are part of
the model; the cart's reference is drawn as a green marker over the track.
Without a scenario the plant falls freely from a small tilt. Closing the
window ends the run.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import replace

import mujoco
import numpy as np

from invpend.params import Plant
from invpend.recipes import Hold
from invpend.runner import simulate
from invpend.scenario import Scenario
from invpend.sim import StopRules, paced
from invpend.trace import Trace

__all__ = ["VIEWER_CLOSED", "free_fall", "view"]

VIEWER_CLOSED = "the viewer was closed"
"""The stop reason of a run whose viewer window was closed."""

_REFERENCE_RGBA = np.array([0.2, 0.8, 0.3, 0.7], np.float32)


def free_fall(plant: Plant, duration: float = 60.0, tilt: float = 0.05) -> Scenario:
    """The plant with no input, released at ``tilt`` [rad] from upright, nothing stopping it (it swings down)."""
    return Scenario(name="free_fall", summary=f"no input, released at {tilt:g} rad from upright", plant=plant.name,
                    duration=duration, x0=(0.0, tilt, 0.0, 0.0), controller=Hold(0.0),
                    stop=StopRules(fall_angle=None, end_stop_margin=None))


class _Window:
    """The ``between`` hook of a viewed run: opens the viewer on the loop's own model and data at its first
    call, then each call applies the script's push, draws the reference, syncs and paces."""

    def __init__(self, plant: Plant, reference, launch, push, on_frame):
        self.plant, self.reference, self.launch, self.push, self.on_frame = plant, reference, launch, push, on_frame
        self.handle = None
        self.pace = paced()

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> str | None:
        if self.handle is None:
            before = set(threading.enumerate())
            self.handle = self.launch(model, data, show_left_ui=False, show_right_ui=False)
            self._threads = set(threading.enumerate()) - before  # the viewer's own (a daemon thread)
            self._frame_the_rig()
        if not self.handle.is_running():
            return VIEWER_CLOSED
        t = float(data.time)
        with self.handle.lock():
            self._draw_reference(0.0 if self.reference is None else float(self.reference(t)))
        self.handle.sync()  # the picture takes the state; the mouse's perturbation goes into data.xfrc_applied
        if self.push is not None:
            self.push(t, model, data)  # after the sync, as the mouse's is: it acts until the next one
        if self.on_frame is not None:
            self.on_frame(self.handle, model, data)
        self.pace(model, data)
        return None

    def _frame_the_rig(self) -> None:
        """A camera in front of the rig that holds the whole track and the pendulum up and down."""
        reach = max(self.plant.cart.travel / 2 + 0.1, 2 * self.plant.pendulum.com_distance)
        with self.handle.lock():
            cam = self.handle.cam
            cam.type = mujoco.mjtCamera.mjCAMERA_FREE
            cam.lookat[:] = (0.0, 0.0, 0.0)
            cam.distance, cam.azimuth, cam.elevation = 3.2 * reach, 90.0, -10.0

    def _draw_reference(self, r: float) -> None:
        scene = self.handle.user_scn
        scene.ngeom = 1
        mujoco.mjv_initGeom(scene.geoms[0], mujoco.mjtGeom.mjGEOM_BOX, np.array([0.004, 0.04, 0.04]),
                            np.array([r, 0.0, 0.0]), np.eye(3).ravel(), _REFERENCE_RGBA)

    def close(self) -> None:
        """Close the window and wait for the viewer's thread: left running into the interpreter's exit, it
        crashes the process (a segmentation fault, seen about two times in three)."""
        if self.handle is not None:
            self.handle.close()
            for thread in self._threads:
                thread.join(timeout=10)


def view(plant: Plant, scenario: Scenario | None = None, *, duration: float | None = None, recorder=None,
         push: Callable[[float, mujoco.MjModel, mujoco.MjData], None] | None = None,
         on_frame: Callable[[object, mujoco.MjModel, mujoco.MjData], None] | None = None,
         launch=None) -> Trace:
    """Run ``scenario`` (its first variant; None: :func:`free_fall`) on ``plant`` in MuJoCo's viewer.

    Args:
        plant: the rig; the viewer shows the model built from it, the one the loop steps.
        scenario: whose controller, estimator, sensors, reference and stop rules run; its own plant is
            replaced by ``plant``.
        duration: simulated time [s] (default: the scenario's; 60 s for a free fall). The run also ends
            when the window is closed (stop reason :data:`VIEWER_CLOSED`) or a stop rule fires.
        recorder: an open :class:`~invpend.record.Recorder` to record the run at the same time, or None.
        push: ``push(t, model, data)`` after each sync, e.g. a scripted shove written to
            ``data.xfrc_applied`` as the mouse's is (tests and demonstrations).
        on_frame: ``on_frame(handle, model, data)`` after each sync (e.g. a screenshot).
        launch: the viewer to open (default ``mujoco.viewer.launch_passive``).

    Returns:
        The trace of the run, as far as it went.
    """
    if launch is None:
        import mujoco.viewer

        launch = mujoco.viewer.launch_passive
    sc = free_fall(plant) if scenario is None else scenario
    if sc.variants:
        sc = replace(sc, **dict(sc.variants[0].changes), variants=())
    if duration is not None:
        sc = replace(sc, duration=duration)
    window = _Window(plant, sc.reference, launch, push, on_frame)
    try:
        trace, *_ = simulate(sc, plant, recorder=recorder, label="view", between=window)
    finally:
        window.close()
    return trace
