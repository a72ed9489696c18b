"""Recording runs to Rerun ``.rrd`` files: the only module that imports ``rerun``.

A :class:`Recorder` is fed by :func:`invpend.sim.run` while the loop runs: at
every chunk boundary (``chunk_seconds`` of simulated time) and on every exit
path, it sends the new samples as column chunks on the ``sim_time``
timeline, in seconds (``send_record_batch``: ``send_columns`` for several
entities in one call) — never one ``log`` call per sample.

What a recording holds (entity paths; every series carries its name and unit,
one quantity and one unit per entity):

===============================  ===============================================
``cart/position``                the track ends ±travel/2 as constant series,
                                 x reference, measured, estimated, true [m]
``pendulum/angle``               θ measured, estimated, true [rad], from upright in [−π, π)
``input/voltage``                the limits ±limit, u commanded, applied [V]
``motor/current``                i [A] (motor plants)
``cart/velocity``                dx/dt estimated, true [m/s]
``pendulum/rate``                dθ/dt estimated, true [rad/s]
``pendulum/energy``              E = ½·Jp·θ̇² + m·g·l·(cos θ − 1), estimated and true [J]
                                 (0 upright at rest, −2·m·g·l hanging at rest)
``estimation_error/x``, ``/theta``, ``/x_rate``, ``/theta_rate``
                                 estimate − true [m], [rad], [m/s], [rad/s]
``events``                       text log: mode switches, saturation, disturbances, stops, errors
``rig/...``                      3D scene at ``display_rate``: track and end stops, cart,
                                 pendulum, force arrow
``run/summary``                  markdown: what ran, the plant's parameters with their units,
                                 the design, and (at the end) every row of the verdict
===============================  ===============================================

Signals that measure the same quantity share an entity (one panel, several
series), so one plot shows the truth next to the estimate, the measurement
and the limit; the truth is sent last, so the viewer draws it on top. The
estimate and its error are recorded only when the controller used an
estimator (otherwise the estimate is the true state).

The file's default layout (:data:`PANELS`): on the right, the pendulum angle,
the cart position and the input, stacked on one time axis; on the left, the
3D rig seen from a fixed eye that frames the whole track and the pendulum up
and down, over a floor below the hanging pendulum (:func:`camera_pose`,
:func:`ground_height`), and below it tabs for the event log, the summary and
one panel per remaining quantity (motor current, estimation errors, rates,
energy). Legends sit in the top-right corner, away from the transient; each
y axis is fitted to its data when the file is closed; a run that stopped
early opens on its event log, one with an estimator on its θ estimation
error, any other on its summary.

What it costs is Rerun's, mostly per call: each chunk of the run goes out as
one record batch for all the scalar entities and one for the 3D scene, and the
static content as one more. A 10 s run at 1 kHz adds about 15 ms
(``benchmarks/bench_record.py``).
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

from invpend.errors import Interrupted, InvpendError
from invpend.model import pendulum_energy, wrap
from invpend.params import Plant, field_names, field_spec

__all__ = ["Recorder", "SERIES", "Series", "TIMELINE", "WebViewerServer", "check_listening", "read_labels",
           "read_named_series", "read_series", "read_summary", "recorded_series", "show_in_notebook", "spawn_viewer"]

TIMELINE = "sim_time"
"""The timeline every sample is on: simulated time [s]."""

_TRUE, _EST, _MEAS, _REF = [31, 119, 180], [255, 127, 14], [44, 160, 44], [120, 120, 120]
_LIMIT = [214, 39, 40]
_LEVEL = {"stop": "WARN", "error": "ERROR", "saturation": "WARN", "mode": "INFO", "disturbance": "INFO",
          "interrupted": "WARN"}


class _HeldSigint:
    """Hold Ctrl-C for a block: a SIGINT that arrives meanwhile only sets ``caught``.

    :meth:`release` then raises it as it would have been (a KeyboardInterrupt
    under Python's default handler). In threads other than the main one,
    where Python never runs signal handlers, it does nothing.
    """

    def __enter__(self) -> _HeldSigint:
        self.caught = False
        self._old = None
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._note)
        return self

    def _note(self, signum, frame) -> None:
        self.caught = True

    def __exit__(self, *exc) -> None:
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)

    def release(self) -> None:
        """Deliver a SIGINT that was held (after the block)."""
        if self.caught:
            self.caught = False
            signal.raise_signal(signal.SIGINT)


@dataclass(frozen=True)
class Series:
    """One recorded scalar series: where it goes, its name and unit, its colour, and how it is computed.

    Attributes:
        entity: the entity path it is a series of (several series share one plot).
        name: its name, e.g. "x measured"; the viewer shows ``name [unit]``.
        unit: its unit, e.g. "m" ("u" is replaced by the drive's input unit).
        colour: RGB.
        value: ``value(rows)`` the column for the :class:`_Rows` being sent.
        needs: "estimate" (only when an estimator ran), "motor" (motor plants) or "".
    """

    entity: str
    name: str
    unit: str
    colour: list[int]
    value: Callable[[_Rows], np.ndarray]
    needs: str = ""

    @property
    def label(self) -> str:
        return f"{self.name} [{self.unit}]"


@dataclass(frozen=True)
class _Rows:
    """The slice of a trace being sent, with the constants drawn as series."""

    trace: object
    rows: slice
    half: np.ndarray  # half the travel [m], one per row
    limit: np.ndarray  # the input limit [V], one per row

    def state(self, j: int) -> np.ndarray:
        return self.trace.state[self.rows, j]

    def estimate(self, j: int) -> np.ndarray:
        return self.trace.estimate[self.rows, j]


def _energy(r: _Rows, source: str) -> np.ndarray:
    column = r.state if source == "true" else r.estimate
    return pendulum_energy(r.trace.plant, column(1), column(3))


SERIES: tuple[Series, ...] = (
    Series("cart/position", "track end −", "m", _LIMIT, lambda r: -r.half),
    Series("cart/position", "track end +", "m", _LIMIT, lambda r: r.half),
    Series("cart/position", "x reference", "m", _REF, lambda r: r.trace.reference[r.rows]),
    Series("cart/position", "x measured", "m", _MEAS, lambda r: r.trace.measured[r.rows, 0]),
    Series("cart/position", "x estimated", "m", _EST, lambda r: r.estimate(0), "estimate"),
    Series("cart/position", "x true", "m", _TRUE, lambda r: r.state(0)),
    # θ from upright, whatever the turns (a swing-up's would end at 2π): as the scope figure and the metrics read it
    Series("pendulum/angle", "θ measured", "rad", _MEAS, lambda r: wrap(r.trace.measured[r.rows, 1])),
    Series("pendulum/angle", "θ estimated", "rad", _EST, lambda r: wrap(r.estimate(1)), "estimate"),
    Series("pendulum/angle", "θ true", "rad", _TRUE, lambda r: wrap(r.state(1))),
    Series("input/voltage", "−limit", "u", _LIMIT, lambda r: -r.limit),
    Series("input/voltage", "+limit", "u", _LIMIT, lambda r: r.limit),
    Series("input/voltage", "u commanded", "u", _EST, lambda r: r.trace.u_commanded[r.rows]),
    Series("input/voltage", "u applied", "u", _TRUE, lambda r: r.trace.u_applied[r.rows]),
    Series("motor/current", "i", "A", _TRUE, lambda r: r.trace.current[r.rows], "motor"),
    Series("cart/velocity", "dx/dt estimated", "m/s", _EST, lambda r: r.estimate(2), "estimate"),
    Series("cart/velocity", "dx/dt true", "m/s", _TRUE, lambda r: r.state(2)),
    Series("pendulum/rate", "dθ/dt estimated", "rad/s", _EST, lambda r: r.estimate(3), "estimate"),
    Series("pendulum/rate", "dθ/dt true", "rad/s", _TRUE, lambda r: r.state(3)),
    Series("pendulum/energy", "E estimated", "J", _EST, lambda r: _energy(r, "estimated"), "estimate"),
    Series("pendulum/energy", "E true", "J", _TRUE, lambda r: _energy(r, "true")),
    Series("estimation_error/x", "x error", "m", _EST, lambda r: r.estimate(0) - r.state(0), "estimate"),
    Series("estimation_error/theta", "θ error", "rad", _EST, lambda r: r.estimate(1) - r.state(1), "estimate"),
    Series("estimation_error/x_rate", "dx/dt error", "m/s", _EST, lambda r: r.estimate(2) - r.state(2),
           "estimate"),
    Series("estimation_error/theta_rate", "dθ/dt error", "rad/s", _EST, lambda r: r.estimate(3) - r.state(3),
           "estimate"),
)
"""Every scalar series a recording holds, in the order sent: the one table the recorder
writes and readers (:func:`read_named_series`, :mod:`invpend.fit_plant`) read by name.
Each entity holds one quantity in one unit (one panel); within it the truth comes last,
so the viewer draws it above the estimate and the measurement."""

PANELS: tuple[tuple[str, str], ...] = (
    ("pendulum/angle", "pendulum angle"), ("cart/position", "cart position"), ("input/voltage", "input"),
    ("motor/current", "motor current"), ("estimation_error/theta", "θ est. error"),
    ("estimation_error/x", "x est. error"), ("estimation_error/theta_rate", "dθ/dt est. error"),
    ("estimation_error/x_rate", "dx/dt est. error"), ("pendulum/rate", "pendulum rate"),
    ("cart/velocity", "cart velocity"), ("pendulum/energy", "pendulum energy"),
)
"""The time-series panels of the layout, in order: the first three stacked on the right; the rest as tabs,
after the event log and the summary, under the 3D view."""


def recorded_series(plant: Plant, estimated: bool) -> list[Series]:
    """The series a run of ``plant`` records (with or without an estimator), units filled in."""
    unit = "V" if plant.motor is not None else "command"  # as the scope figure labels a force drive's input
    chosen = [s for s in SERIES if (s.needs != "estimate" or estimated) and (s.needs != "motor" or plant.motor)]
    return [replace(s, unit=unit) if s.unit == "u" else s for s in chosen]


def _padded(low: float, high: float) -> tuple[float, float]:
    """A y range that shows [low, high] with a margin (and a small one around a constant)."""
    pad = 0.08 * (high - low) or 0.05 * max(abs(low), 1e-3)
    return low - pad, high + pad


def camera_pose(plant: Plant) -> tuple[list[float], list[float]]:
    """The 3D view's fixed eye and the point it looks at [m]: in front of the rig, framing the
    whole track with its end stops and the pendulum both upright and hanging."""
    half, reach = plant.cart.travel / 2 + 0.07, 2 * plant.pendulum.com_distance
    distance = max(1.8 * half, 2.3 * reach)  # the track across the view's width, ±reach within its height
    return [0.1 * distance, -distance, 0.15 * distance], [0.0, 0.0, 0.0]


def ground_height(plant: Plant) -> float:
    """Where the 3D view's floor grid lies: below the hanging pendulum's lowest point [m]."""
    return -2 * plant.pendulum.com_distance - 0.05


def _blueprint(plant: Plant, estimated: bool, ranges: dict[str, tuple[float, float]] | None = None,
               stopped: bool = False, duration: float | None = None) -> rrb.Blueprint:
    """The file's default layout.

    With ``ranges`` (entity -> data min, max), each panel's y axis fits its data;
    with ``stopped`` (the run ended early), the event log is the tab shown; with
    ``duration`` [s], the time axes show the whole run (Rerun's own default is a
    minute around the time cursor, which hides most of a long run).
    """
    entities = {s.entity for s in recorded_series(plant, estimated)}
    whole = None
    if duration:
        edge = rr.encodings.TimeRangeBoundary.absolute
        whole = rrb.TimeAxis(view_range=rr.encodings.TimeRange(start=edge(seconds=0.0), end=edge(seconds=duration)))

    def series(entity, name):
        span = (ranges or {}).get(entity)
        axis = rrb.ScalarAxis(range=_padded(*span)) if span else None
        return rrb.TimeSeriesView(origin="/", contents=[entity], name=name, axis_y=axis, axis_x=whole,
                                  plot_legend=rrb.PlotLegend(corner=rrb.Corner2D.RightTop))

    views = [series(entity, name) for entity, name in PANELS if entity in entities]
    eye, target = camera_pose(plant)
    rig = rrb.Spatial3DView(origin="rig", name="rig", eye_controls=rrb.EyeControls3D(
        kind=rrb.Eye3DKind.Orbital, position=eye, look_target=target, eye_up=[0, 0, 1]), line_grid=rrb.LineGrid3D(
        plane=rr.components.Plane3D([0, 0, 1], ground_height(plant)), spacing=0.1))
    events = rrb.TextLogView(origin="events", name="events", columns=rrb.archetypes.TextLogColumns(
        text_log_columns=[rrb.encodings.TextLogColumn(kind, visible=kind != "EntityPath")
                          for kind in ("LogLevel", "Body", "EntityPath")]))
    summary = rrb.TextDocumentView(origin="run", name="summary")
    tabs = [events, summary, *views[3:]]
    # shown first: the event log of a run that stopped, the θ estimation error of one with an estimator, else the
    # summary (what ran, the design, the verdict)
    shown = 0 if stopped else next((k for k, v in enumerate(tabs) if v.name == "θ est. error"), 1)
    more = rrb.Tabs(*tabs, active_tab=shown)
    left = rrb.Vertical(rig, more, row_shares=[1, 1])
    return rrb.Blueprint(rrb.Horizontal(left, rrb.Vertical(*views[:3]), column_shares=[2, 3]), collapse_panels=True)


def _send_batch(rec: rr.RecordingStream, entities: dict[str, list], times: np.ndarray | None = None) -> None:
    """Send several entities' component columns in one call: one record batch, split by Rerun per entity.

    ``entities`` maps an entity path to its columns (``rr.ComponentColumn``, one
    row per time in ``times`` [s]) or, with ``times`` None, to an archetype
    logged statically. One call per run chunk instead of one per entity: each
    call into Rerun costs about 0.2 ms, whatever its size.
    """
    fields, arrays = [], []
    if times is not None:
        index = rr.TimeColumn(TIMELINE, duration=times).as_arrow_array()
        fields.append(pa.field(TIMELINE, index.type, metadata={"rerun:kind": "index", "rerun:index_name": TIMELINE}))
        arrays.append(index)
    for entity, content in entities.items():
        for column in (content if times is not None else content.as_component_batches()):
            descriptor, array = column.component_descriptor(), column.as_arrow_array()
            if times is None:  # a static archetype: all its instances in one row
                array = pa.ListArray.from_arrays(pa.array([0, len(array)], pa.int32()), array)
            fields.append(pa.field(f"/{entity}:{descriptor.component}", array.type, metadata={
                "rerun:kind": "data", "rerun:entity_path": f"/{entity}", "rerun:archetype": descriptor.archetype,
                "rerun:component": descriptor.component, "rerun:component_type": descriptor.component_type}))
            arrays.append(array)
    rec.send_record_batch(pa.RecordBatch.from_arrays(arrays, schema=pa.schema(fields)),
                          index=TIMELINE if times is not None else None)


def _plant_table(plant: Plant) -> list[str]:
    lines = ["| parameter | value |", "|---|---|", f"| gravity | {plant.gravity:g} m/s² |"]
    for dotted in field_names():
        if "." in dotted and getattr(plant, dotted.partition(".")[0]) is not None:
            value, unit = plant.value(dotted), field_spec(dotted).unit
            lines.append(f"| {dotted} | {value:g} {unit} |" if unit else f"| {dotted} | {value:g} |")
    return lines


def _rig(plant: Plant) -> dict[str, object]:
    """The 3D rig's static parts: entity -> archetype (metres; z up, the track along x)."""
    half, l = plant.cart.travel / 2, plant.pendulum.com_distance
    stop = half + 0.055  # where the cart's end (0.05 m from its centre) meets the stop
    return {
        "rig": rr.ViewCoordinates.RIGHT_HAND_Z_UP,
        "rig/track": rr.Boxes3D(centers=[[0, 0, -0.03], [-stop, 0, -0.01], [stop, 0, -0.01]],
                                half_sizes=[[half + 0.06, 0.01, 0.004], [0.005, 0.02, 0.02], [0.005, 0.02, 0.02]],
                                colors=[[115, 115, 128], _LIMIT, _LIMIT]),
        "rig/cart": rr.Boxes3D(half_sizes=[[0.05, 0.04, 0.02]], colors=[[51, 102, 204]]),
        "rig/cart/pendulum": rr.LineStrips3D([[[0, 0, 0], [0, 0, 2 * l]]], radii=0.006, colors=[[230, 153, 26]]),
    }


class Recorder:
    """Writes one run to an ``.rrd`` file.

    Args:
        path: the file to write; it is created by :meth:`begin`. None: no file (``stream_to`` only).
        overwrite: replace an existing file (otherwise refuse with an error).
        every: keep every N-th sample of the time series (thinning long runs).
        chunk_seconds: simulated time per column chunk sent while running [s].
        display_rate: rate of the 3D scene [Hz].
        stream_to: also stream everything, as it is sent, to the Rerun viewer or gRPC server at this
            URL (:func:`spawn_viewer`, :class:`WebViewerServer`, or one already running) — the same
            entities, samples and blueprint as the file.

    Use as a context manager, or call :meth:`close`; the file is complete and
    readable after close, whatever happened in between. Its calls hold
    Ctrl-C until they are done (and then raise it), so an interrupted run
    leaves whole chunks: every series the same length. Leaving the context
    on a Ctrl-C (KeyboardInterrupt or :class:`~invpend.errors.Interrupted`)
    ends the recording with an "interrupted" event.
    """

    def __init__(self, path: str | os.PathLike | None, *, overwrite: bool = False, every: int = 1,
                 chunk_seconds: float = 5.0, display_rate: float = 100.0, stream_to: str | None = None):
        if path is None and stream_to is None:
            raise InvpendError("a recording needs a file to write or a viewer to stream to")
        if stream_to is not None:  # before the run: a viewer that is not there would lose it, after a long wait
            check_listening(stream_to, given="stream_to=")
        self.stream_to = stream_to
        self.path = None if path is None else Path(path)
        if self.path is not None:
            if self.path.exists() and not overwrite:
                raise InvpendError(f"{self.path}: exists; refusing to overwrite it (overwrite=True; --force on the "
                                   "command line)")
            if self.path.parent.exists() and not self.path.parent.is_dir():
                raise InvpendError(f"{self.path}: {self.path.parent} is a file, not a folder")
            if not self.path.parent.is_dir():
                raise InvpendError(f"{self.path}: folder {self.path.parent} does not exist")
        if not (isinstance(every, int) and every >= 1):
            raise InvpendError(f"--rrd-every must be a whole number >= 1, got {every!r}")
        self.every = every
        self.chunk_seconds = chunk_seconds
        self.display_rate = display_rate
        self._rec: rr.RecordingStream | None = None
        self._sent = 0  # samples already sent
        self._events_sent = 0
        self._t_end = 0.0  # time of the last sample sent [s]
        self._interrupted = False  # an "interrupted" event has been sent
        self._stopped = False  # a stop, error or "interrupted" event has been sent
        self.created = False  # by begin: the file exists and is this recording
        self._closed = False
        self._last: np.ndarray | None = None  # the final state of the run sent whole (one run a recording)

    @property
    def t_end(self) -> float:
        """Time of the last sample sent [s] (0 before any)."""
        return self._t_end

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(interrupted=exc_type is not None and issubclass(exc_type, (KeyboardInterrupt, Interrupted)))

    def close(self, *, interrupted: bool = False) -> None:
        """Write the summary, flush everything to disk and close the file.

        With ``interrupted``, the recording ends with an "interrupted" event
        (unless it has one). Ctrl-C cannot stop a close: it is held until
        the file is closed, then raised (unless the close is already part of
        an interruption); one that arrives before the final flush also ends
        the recording with the event, one during the flush finds it complete.
        """
        if self._rec is None:
            self._closed = True
            return
        rec = self._rec
        with _HeldSigint() as held:
            try:
                if interrupted or held.caught:
                    self._mark_interrupted()
                doc = [self._about, "", "## plant", "", f"{self._plant.name}", "", *_plant_table(self._plant), "",
                       self._verdict]
                rec.log("run/summary", rr.TextDocument("\n".join(doc), media_type=rr.MediaType.MARKDOWN), static=True)
                rec.send_blueprint(_blueprint(self._plant, self._estimated, self._ranges, self._stopped, self._t_end))
                if held.caught:
                    self._mark_interrupted()
            finally:
                self._rec, self._closed = None, True
                rec.disconnect()  # flushes, writes the footer and closes the file before returning
        if not interrupted:
            held.release()

    @property
    def interrupted(self) -> bool:
        """Whether the recording ends with an "interrupted" event (it was cut short by Ctrl-C)."""
        return self._interrupted

    def _mark_interrupted(self) -> None:
        if not self._interrupted:
            self._send_events([(self._t_end, "interrupted", "the recording was stopped by Ctrl-C")])

    def begin(self, plant: Plant, *, title: str, input_limit: float, estimated: bool, about: str = "") -> None:
        """Create the file with its static content: series styles, the 3D rig (and, when streaming, the
        blueprint; a file gets it at :meth:`close`).

        Args:
            plant: the rig.
            title: a name for the run (the scenario's name).
            input_limit: the loop's clamp on |u| [V].
            estimated: whether the controller used an estimator.
            about: markdown describing the run (scenario, design), shown in
                the summary until :meth:`summary` replaces it.
        """
        self._plant = plant
        self._half, self._limit = plant.cart.travel / 2, input_limit
        self._about, self._verdict = about, ""
        self._series, self._estimated = recorded_series(plant, estimated), estimated
        self._ranges: dict[str, tuple[float, float]] = {}  # entity -> (min, max) of what was sent
        entities = dict.fromkeys(s.entity for s in self._series)
        # min-max aggregation: zoomed out over a long run, a panel keeps each pixel's extremes (a saturation, a
        # peak of current) where Rerun's default averages them away
        styles = {e: rr.SeriesLines(names=[s.label for s in self._series if s.entity == e],
                                    colors=[s.colour for s in self._series if s.entity == e],
                                    aggregation_policy=rr.components.AggregationPolicy.MinMax) for e in entities}
        with _HeldSigint() as held:
            rec = rr.RecordingStream("invpend")
            sinks = [] if self.stream_to is None else [rr.GrpcSink(self.stream_to)]
            try:
                rec.set_sinks(*([rr.FileSink(str(self.path))] if self.path else []), *sinks)
            except RuntimeError as exc:  # the folder vanished or became unwritable since the check
                raise InvpendError(f"{self.path}: cannot be written ({exc})") from None
            self._rec, self.created = rec, True
            rec.send_recording_name(title)
            if self.stream_to is not None:  # a viewer watching now lays the run out from the start; a file gets
                # its blueprint once, at close, with the y ranges fitted (each costs ~6 ms of Rerun's Python)
                rec.send_blueprint(_blueprint(plant, estimated))
            _send_batch(rec, {**styles, **_rig(plant)})
        held.release()

    def send(self, trace, *, final: bool = True) -> None:
        """Send the samples of ``trace`` not sent yet; with ``final``, also its events.

        Events wait for the final send because one still in progress (a
        saturation span) may grow in a later chunk. A recorder not begun yet
        (:func:`invpend.sim.run` called with it directly) begins here, titled
        with the plant's name.
        """
        if self._closed:
            raise InvpendError(f"recorder {self.path or self.stream_to}: closed (its `with` block has ended): record "
                               "inside it")
        if self._last is not None and not (len(trace) == self._sent and np.array_equal(trace.state[-1], self._last)):
            raise InvpendError(f"recorder {self.path or self.stream_to}: it holds a whole run already (to t = "
                               f"{self._t_end:g} s); give each run a Recorder of its own")
        if not self.created:  # full state: the "estimate" is the true state itself
            n = trace.estimate.shape[1]
            self.begin(trace.plant, title=trace.plant.name, input_limit=trace.input_limit,
                       estimated=n > 0 and not np.array_equal(trace.estimate, trace.state[:, :n]))
        n = len(trace)
        first = -(-self._sent // self.every) * self.every  # the next multiple of `every`
        rows = slice(first, n, self.every)  # a slice: views of the trace's arrays, no copies
        with _HeldSigint() as held:
            if first < n:
                self._send_rows(trace, rows)
            if final and n and (n - 1) % self.every and n > self._sent:  # thinned: the run's last sample too
                self._send_rows(trace, slice(n - 1, n))
            if n > self._sent:
                self._t_end = float(trace.t[n - 1])
            self._sent = max(self._sent, n)
            if final:
                self._send_events(trace.events[self._events_sent:])
                self._events_sent = len(trace.events)
                self._last = trace.state[-1].copy() if n else np.zeros(0)
        held.release()

    def _send_rows(self, trace, rows: slice) -> None:
        descriptor = rr.Scalars.descriptor_scalars()

        def scalars(*columns):
            # One time step per row, k series: the column built directly (Scalars.columns
            # re-validates and re-partitions the whole array on every call).
            values = np.column_stack(columns)
            n, k = values.shape
            return [rr.ComponentColumn(descriptor, rr.components.ScalarBatch(values.ravel()),
                                       offsets=np.arange(0, n * k + 1, k, dtype=np.int32))]

        count = len(trace.t[rows])
        view = _Rows(trace, rows, np.full(count, self._half), np.full(count, self._limit))
        columns: dict[str, list[np.ndarray]] = {}
        for one in self._series:
            columns.setdefault(one.entity, []).append(one.value(view))
        series = {entity: scalars(*values) for entity, values in columns.items()}
        for entity, values in columns.items():
            finite = np.concatenate(values)
            finite = finite[np.isfinite(finite)]
            if finite.size:
                low, high = self._ranges.get(entity, (np.inf, -np.inf))
                self._ranges[entity] = (min(low, float(finite.min())), max(high, float(finite.max())))
        _send_batch(self._rec, series, trace.t[rows])
        self._send_scene(trace, rows)

    def _send_scene(self, trace, rows: slice) -> None:
        step = max(1, round(1.0 / (self.display_rate * trace.control_period)))
        frames = np.arange(rows.start, rows.stop, rows.step)
        frames = frames[frames % step == 0]
        if not frames.size:
            return
        x, theta = trace.state[frames, 0], trace.state[frames, 1]
        zeros = np.zeros_like(x)
        quaternion = np.column_stack([zeros, np.sin(theta / 2), zeros, np.cos(theta / 2)])  # about +y, xyzw
        plant = trace.plant
        if plant.motor is None:
            force = plant.force.gain * trace.u_applied[frames]
        else:
            force = plant.motor.torque_constant * plant.motor.transmission * trace.current[frames]
        length = 0.15 * force / plant.largest_force  # the drive's largest force draws 0.15 m
        _send_batch(self._rec, {
            "rig/cart": rr.Transform3D.columns(translation=np.column_stack([x, zeros, zeros])),
            "rig/cart/pendulum": rr.Transform3D.columns(quaternion=quaternion),
            "rig/cart/force": rr.Arrows3D.columns(vectors=np.column_stack([length, zeros, zeros]),
                                                  origins=np.tile([0.0, 0.0, 0.03], (len(frames), 1))),
        }, trace.t[frames])

    def _send_events(self, events) -> None:
        if not events:
            return
        self._interrupted |= any(kind == "interrupted" for _, kind, _ in events)
        self._stopped |= any(kind in ("stop", "error", "interrupted") for _, kind, _ in events)
        times, kinds, texts = zip(*events)
        _send_batch(self._rec, {"events": rr.TextLog.columns(text=[f"{k}: {t}" for k, t in zip(kinds, texts)],
                                                             level=[_LEVEL.get(k, "INFO") for k in kinds])},
                    np.array(times, float))

    def event(self, t: float, kind: str, text: str) -> None:
        """One text event at simulated time ``t`` [s] (``kind``: stop, error, mode, interrupted, ...)."""
        with _HeldSigint() as held:
            self._send_events([(t, kind, text)])
        held.release()

    def summary(self, verdict_markdown: str) -> None:
        """The verdict for the run's summary document (written at close, after what ran and the plant)."""
        self._verdict = verdict_markdown


def grpc_address(url: str, given: str = "--connect ") -> tuple[str, int]:
    """``(host, port)`` of a Rerun gRPC URL such as ``rerun+http://127.0.0.1:9876/proxy`` (``given``: what the error
    puts before the URL, the option or argument that gave it)."""
    from urllib.parse import urlparse

    parsed = urlparse(url)
    try:
        port = parsed.port  # urllib raises for a port out of range or not a number
    except ValueError:
        port = None
    if not parsed.scheme.startswith("rerun") or not parsed.hostname or port is None:
        raise InvpendError(f"{given}{url}: expected a Rerun gRPC URL such as rerun+http://127.0.0.1:9876/proxy")
    return parsed.hostname, port


def check_listening(url: str, timeout: float = 2.0, given: str = "--connect ") -> str:
    """The URL, once a viewer or server answers at its address; else one line saying none does (``given``: as for
    :func:`grpc_address`)."""
    import socket

    host, port = grpc_address(url, given)
    try:
        socket.create_connection((host, port), timeout=timeout).close()
    except OSError as exc:
        raise InvpendError(f"{given}{url}: no Rerun viewer or server is listening at {host}:{port} "
                           f"({exc.strerror or exc}); start one with `rerun` or use --spawn") from None
    return url


def spawn_viewer(port: int = 9876) -> str:
    """Start a native Rerun viewer in its own process, listening on ``port``; the URL to stream to."""
    import shutil
    import sys

    viewer = shutil.which("rerun", path=os.path.dirname(sys.executable)) or shutil.which("rerun")
    if viewer is None:
        raise InvpendError("--spawn: no Rerun viewer (`rerun`) beside this Python or on PATH; rerun-sdk installs it")
    rr.init("invpend")  # rr.spawn does nothing ("Rerun is disabled") until the SDK is initialised
    try:
        rr.spawn(port=port, connect=False, hide_welcome_screen=True, executable_path=viewer)
    except RuntimeError as exc:
        raise InvpendError(f"--spawn: the Rerun viewer did not start ({str(exc).splitlines()[0]})") from None
    return f"rerun+http://127.0.0.1:{port}/proxy"


class WebViewerServer:
    """A gRPC server in this process that keeps what it is sent, and a web viewer connected to it.

    ``url`` is where recorders stream to; ``address`` the page to open in a browser. Both live as long
    as this process (and this object) does: the caller keeps the process running until the user is done.
    """

    def __init__(self, grpc_port: int = 9876, web_port: int = 9090):
        import socket
        from urllib.parse import quote

        for port in (grpc_port, web_port):  # Rerun only logs a port it cannot listen on, and serves nothing
            with socket.socket() as probe:
                probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # a closed server's TIME_WAIT is free
                try:
                    probe.bind(("0.0.0.0", port))
                except OSError as exc:
                    raise InvpendError(f"--serve: port {port} on this machine is taken ({exc.strerror}); stop "
                                       "what listens there, or stream to it with --connect") from None

        self._host = rr.RecordingStream("invpend-server")  # owns the server: it stops when this is disconnected
        self.url = rr.serve_grpc(grpc_port=grpc_port, recording=self._host)
        rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=self.url)
        self.address = f"http://localhost:{web_port}/?url={quote(self.url, safe='')}"

    def close(self) -> None:
        self._host.disconnect()


def show_in_notebook(path: str | os.PathLike, *, width: int | None = None, height: int = 640):
    """Show a recording written by invpend, with its layout, in the Rerun viewer inline in a Jupyter
    notebook (``rerun-notebook``); returns the viewer widget, already displayed."""
    import rerun.notebook

    rec = rr.RecordingStream("invpend")
    viewer = rerun.notebook.Viewer(width=width, height=height, recording=rec)
    viewer.display()
    rec.log_file_from_path(str(path))  # the file's chunks and its blueprint, replayed into the widget
    return viewer


def read_rrd(path: str | os.PathLike, readers: tuple[Callable, ...], error: type[InvpendError] = InvpendError) -> list:
    """``[read(path) for read in readers]`` (:func:`read_named_series`, :func:`read_summary`, ...), rerun's own
    notes on a damaged file ("no footer") silenced: a file that fails is one ``error`` naming it and what it is
    (not a Rerun recording, or a damaged or truncated one)."""
    import warnings

    if not Path(path).is_file():
        raise error(f"{path}: no such file")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return [read(path) for read in readers]
    except Exception as exc:  # rerun raises RuntimeError for a damaged file; any failure here is the file's
        why = " ".join(str(exc).split()).removeprefix(f"Failed to read RRD file at {path}: ")
        kind = "not a Rerun recording" if "Not an RRD file" in why or "too small" in why \
            else "a damaged or truncated Rerun recording"
        raise error(f"{path}: {kind} ({why})") from None


def read_summary(path: str | os.PathLike) -> str:
    """The markdown of a recording's summary document (what ran, the plant, the verdict); "" without one."""
    for chunk in rr.chunk.RrdReader(str(path)).stream():
        batch = chunk.to_record_batch()
        if chunk.entity_path.lstrip("/") == "run/summary" and "TextDocument:text" in batch.schema.names:
            text = batch.column("TextDocument:text").to_pylist()[-1]
            return text[0] if isinstance(text, list) else text
    return ""


def read_series(path: str | os.PathLike) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The scalar series of an ``.rrd`` file: entity path -> (times [s], values (n, k)), in time order."""
    parts: dict[str, list[tuple[np.ndarray, list]]] = {}
    for chunk in rr.chunk.RrdReader(str(path)).stream():
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if TIMELINE not in names or "Scalars:scalars" not in names:
            continue
        t = batch.column(TIMELINE).cast("int64").to_numpy() * 1e-9
        parts.setdefault(chunk.entity_path, []).append((t, batch.column("Scalars:scalars").to_pylist()))
    out = {}
    for entity, chunks in parts.items():
        t = np.concatenate([c[0] for c in chunks])
        values = np.array([row for c in chunks for row in c[1]], dtype=float)
        order = np.argsort(t, kind="stable")
        out[entity] = (t[order], values[order])
    return out


def read_events(path: str | os.PathLike) -> list[tuple[float, str, str]]:
    """The recording's events as ``(t [s], kind, text)`` in time order (kind: stop, interrupted, mode, ...)."""
    events = []
    for chunk in rr.chunk.RrdReader(str(path)).stream():
        batch = chunk.to_record_batch()
        if chunk.entity_path.lstrip("/") == "events" and "TextLog:text" in batch.schema.names:
            times = batch.column(TIMELINE).cast("int64").to_numpy() * 1e-9
            for t, text in zip(times, batch.column("TextLog:text").to_pylist()):
                kind, _, body = (text[0] if isinstance(text, list) else text).partition(": ")
                events.append((float(t), kind, body))
    return sorted(events, key=lambda e: e[0])


def read_labels(path: str | os.PathLike) -> dict[str, list[str]]:
    """Each series entity's labels as the recording styles them, units included: ``{"input/voltage":
    ["u commanded [V]", ...]}``."""
    labels: dict[str, list[str]] = {}
    for chunk in rr.chunk.RrdReader(str(path)).stream():
        batch = chunk.to_record_batch()
        if chunk.is_static and "SeriesLines:names" in batch.schema.names:
            labels[chunk.entity_path.lstrip("/")] = batch.column("SeriesLines:names").to_pylist()[-1]
    return labels


def read_named_series(path: str | os.PathLike) -> dict[tuple[str, str], tuple[np.ndarray, np.ndarray]]:
    """The scalar series of an ``.rrd`` file by name: ``(entity, name) -> (times [s], values)``.

    Names are those of :data:`SERIES` (e.g. ``("cart/position", "x measured")``), read from the
    recording's own series styles, so a reader never decodes a column by its position.
    """
    names = {entity: [label.rsplit(" [", 1)[0] for label in labels] for entity, labels in read_labels(path).items()}
    out = {}
    for entity, (t, values) in read_series(path).items():
        for k, name in enumerate(names.get(entity.lstrip("/"), [])[: values.shape[1]]):
            out[(entity.lstrip("/"), name)] = (t, values[:, k])
    return out
