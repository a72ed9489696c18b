"""Batched sweep samples: many closed loops in one process, on ``mujoco.rollout``'s threads.

A sweep of a linear scenario (every piece has a ``program()``, so the loop
runs in the compiled callback of :mod:`invpend.compiled`) runs its samples
here, a few dozen at a time (:data:`BATCH`), with one ``mujoco.rollout``
call per batch on ``threads`` native threads (one per core by default),
with the kernel of the samples' configuration installed as the control
callback for the call (samples of two configurations: a call each). The
process pool and Dask (:mod:`invpend.sweep`) remain for the rest: swing-up,
the nonlinear observer, user-written controllers, and more machines.

Each sample has its own state and nothing of it is process-global: its own
``MjModel`` (the perturbed plant, compiled as the one-by-one path compiles
it), its own :class:`invpend.sim.ClosedLoop` (buffers, the noise drawn from
``seed + index``, the reference) and its own compiled run
(:class:`invpend.compiled.Run`: the header and work arrays). The controller
and the estimator are designed once on the nominal plant (once per input
limit), as the one-by-one path designs them, and only their read-only
programs are used.

How a sample's run reaches the callback. The callback finds its run through
the header address in ``d->userdata[0]``; rollout takes one ``MjData`` per
*thread*, not per sample, so the address cannot sit there once and for all.
It is passed as the rollout's control instead: ``control_spec =
mjSTATE_USERDATA`` (the model has ``nuserdata = 1``) and a control array
holding, for every sample and step, the address stored in a double's bits.
Rollout (``python/mujoco/rollout.cc``) sets the sample's full physics state
(``mjSTATE_FULLPHYSICS``: time, qpos, qvel, act, from the loop's own
``MjData`` after the initial state was written), zeroes the warm start and
then, before every ``mj_step``, sets the control state (only userdata here)
and leaves ``ctrl`` and ``qfrc_applied`` alone, so they are the callback's:
it zeroes them at a run's first step (an ``MjData`` reused from the thread's
previous sample carries its last command and pushes). The state and sensor
outputs are not asked for (``skip_checks`` with no output arrays): the trace
is the loop's own buffers, which the callback fills.

Each rollout does the run's physics steps plus one: the last step's callback
takes the final sample, which the one-by-one path takes in its closing
``mj_forward``. A stopped run (end stop, fall, non-finite state) keeps
stepping to the end of its rollout but its callback does nothing more. A run
that does not reach its end (rollout ends a rollout early on a MuJoCo
warning, and MuJoCo's reset of a bad state clears the userdata) is run
again one by one, as are samples whose perturbed plant the compiled loop
refuses: the rows are then the one-by-one rows by construction.

While one batch steps on the rollout threads (the GIL released), the calling
thread judges the previous batch and prepares the next one.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace

import mujoco
import mujoco.rollout
import numpy as np

from invpend import profiler, sweep
from invpend.params import Plant, PlantError, plant_reason
from invpend.runner import initial_state
from invpend.sampling import Sample
from invpend.sim import PYTHON_LOOP, ClosedLoop, LoopSettings, borrowed_data, control_callback

__all__ = ["BATCH", "BatchedSweep", "batched_sweep"]

BATCH = 32
"""Samples per ``mujoco.rollout`` call: enough to keep the threads busy, few enough to keep memory small."""

_USERDATA = int(mujoco.mjtState.mjSTATE_USERDATA)
_FULLPHYSICS = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)


def default_threads() -> int:
    """One thread per core this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return os.cpu_count() or 1


@dataclass
class _Ready:
    """A sample ready to step: its scenario (seeded), loop, compiled run and initial full-physics state."""

    sample: Sample
    sc: object
    loop: ClosedLoop
    engine: object
    state0: np.ndarray

    @property
    def signature(self) -> tuple:
        """What rollout needs equal across one call: the model's sizes, and the steps."""
        m = self.loop.model
        return (m.nq, m.nv, m.na, m.nu, m.nbody, m.njnt, m.ngeom, m.nsensordata, m.nuserdata, m.neq, m.nmocap,
                m.nbuffer, m.narena, self.state0.size, self.loop.settings.physics_steps)


@dataclass
class BatchedSweep:
    """A linear scenario's samples, batched on ``threads`` rollout threads in this process.

    Build it with :func:`batched_sweep` (which says why not when the
    scenario cannot be batched); :meth:`run` runs samples. After a run,
    ``batched`` counts the samples that stepped in a batch and ``one_by_one``
    lists the indices of those run one by one instead (with the reason).
    """

    sc: object  # the Scenario as a sweep runs it (sweep.scenario_for_samples)
    nominal: Plant
    threads: int
    batch_size: int = BATCH
    batched: int = 0
    one_by_one: dict[int, str] = field(default_factory=dict)
    _designs: dict = field(default_factory=dict, repr=False)

    # -- the pieces, as runner.simulate makes them --------------------------------------------------------------

    @staticmethod
    def _limit(sc, plant: Plant) -> float:
        return plant.input_limit if sc.input_limit is None else min(sc.input_limit, plant.input_limit)

    def _design(self, sc, limit: float):
        """The controller and estimator for ``limit``, designed once on the nominal plant (as simulate does)."""
        if limit not in self._designs:
            nominal, dt = self.nominal, sc.control_period
            controller = sc.controller(nominal, dt, limit)
            estimator = None if sc.estimator is None else sc.estimator(nominal, dt)
            self._designs[limit] = controller, estimator
        return self._designs[limit]

    def _prepare(self, sample: Sample, plant: Plant) -> _Ready | str:
        """The sample's loop and compiled run (attached to nothing yet), or why it cannot run batched."""
        sc = replace(self.sc, seed=sample.seed)
        x0 = initial_state(sc, plant)
        limit = self._limit(sc, plant)
        controller, estimator = self._design(sc, limit)
        sensors = sc.sensors(plant) if callable(sc.sensors) else sc.sensors
        settings = LoopSettings.checked(plant, duration=sc.duration, control_period=sc.control_period,
                                        timestep=sc.timestep, input_limit=limit, delay=sc.delay,
                                        disturbances=sc.disturbances, stop=sc.stop)
        with borrowed_data(plant, settings.timestep) as data:  # the MjData serves only for the initial state
            loop = ClosedLoop(plant, controller, estimator, sensors, sc.reference, settings, x0=x0, seed=sc.seed,
                              compiled=True, data=data)
            engine = loop._compiled_run()  # the loop's buffers wired to a compiled run, as execute does
            if engine is None:
                return loop.path_note
            engine.detach()  # the header reaches the callback through the rollout's control instead
            loop._engine = engine
            state0 = np.empty(mujoco.mj_stateSize(loop.model, _FULLPHYSICS))
            mujoco.mj_getState(loop.model, data, state0, _FULLPHYSICS)
        return _Ready(sample, sc, loop, engine, state0)

    # -- running ---------------------------------------------------------------------------------------------------

    def run(self, samples: list[Sample], *, progress=None) -> tuple[list[dict], bool]:
        """Run every sample; ``(rows in sample order, interrupted)``, as :func:`invpend.sweep.run_sweep`.

        Ctrl-C stops the sweep (the batch stepping finishes first, a fraction
        of a second): the samples finished so far are returned.

        Raises:
            SampleFailed: a sample raised; the samples finished so far are its ``rows``.
        """
        self.batched, self.one_by_one = 0, {}
        done: dict[int, dict] = {}
        current = None
        try:
            plants = self._plants(samples, done, progress)
            later = self._batches(plants, done, progress)
            for sample in later:  # outside the batches: the one-by-one path, with its own callback
                current = sample
                done[sample.index] = sweep.evaluate_on(self.sc, self.nominal, sample)
                _tick(progress)
        except KeyboardInterrupt:
            return _in_order(done), True
        except _Failed as failed:
            raise sweep.SampleFailed(_in_order(done), failed.sample, failed.error) from failed.error
        except Exception as exc:
            if current is None:
                raise
            raise sweep.SampleFailed(_in_order(done), current, exc) from exc
        return _in_order(done), False

    def _plants(self, samples, done, progress) -> list[tuple[Sample, Plant]]:
        """The perturbed plants of the valid samples (the invalid ones written as such); every design made."""
        nominal, base = self.nominal, self.sc
        out = []
        for sample in samples:
            try:
                plant = nominal.with_values(sample.values)
            except PlantError as exc:
                done[sample.index] = sweep.invalid_row(sample, plant_reason(exc, nominal))
                _tick(progress)
                continue
            try:
                self._design(base, self._limit(base, plant))  # before the callback is installed: designs linearise
            except Exception as exc:
                raise _Failed(sample, exc) from exc
            out.append((sample, plant))
        return out

    def _batches(self, plants, done, progress) -> list[Sample]:
        """Step the samples batch by batch; the samples left for the one-by-one path."""
        later: list[Sample] = []
        chunks = [plants[i:i + self.batch_size] for i in range(0, len(plants), self.batch_size)]
        if not chunks:
            return later
        datas: dict[tuple, list[mujoco.MjData]] = {}
        with mujoco.rollout.Rollout(nthread=self.threads if self.threads > 1 else 0) as pool, \
                profiler.off(), ThreadPoolExecutor(1) as stepper:
            ready, previous = self._prepared(chunks[0], later), []
            for chunk in chunks[1:] + [None]:
                stepping = stepper.submit(self._step, pool, datas, ready)
                try:
                    self._finish(previous, done, later, progress)  # while the batch steps
                    upcoming = [] if chunk is None else self._prepared(chunk, later)
                finally:
                    _wait(stepping)  # also on Ctrl-C or an error: the threads write into these samples' arrays
                previous, ready = ready, upcoming
            self._finish(previous, done, later, progress)
        return later

    def _prepared(self, chunk, later) -> list[_Ready]:
        out = []
        for sample, plant in chunk:
            try:
                item = self._prepare(sample, plant)
            except Exception as exc:
                raise _Failed(sample, exc) from exc
            if isinstance(item, str):
                self.one_by_one[sample.index] = item
                later.append(sample)
            else:
                out.append(item)
        return out

    def _step(self, pool, datas, ready: list[_Ready]) -> None:
        """One ``mujoco.rollout`` call per group of samples whose models rollout can step together and whose
        runs one compiled kernel does (installed for the call)."""
        groups: dict[tuple, list[_Ready]] = {}
        for item in ready:
            groups.setdefault((item.signature, item.engine.shape), []).append(item)
        for (signature, _), items in groups.items():
            if signature not in datas:
                count = max(1, self.threads)
                datas[signature] = [mujoco.MjData(items[0].loop.model) for _ in range(count)]
            nstep = signature[-1] + 1  # the physics steps, and one whose callback takes the final sample
            headers = np.array([item.engine.header.ctypes.data for item in items], np.int64).view(np.float64)
            control = np.ascontiguousarray(np.broadcast_to(headers[:, None, None], (len(items), nstep, 1)))
            state0 = np.ascontiguousarray(np.stack([item.state0 for item in items]))
            with control_callback(items[0].engine.callback):
                pool.rollout([item.loop.model for item in items], datas[signature], state0, control,
                             control_spec=_USERDATA, skip_checks=True, nstep=nstep, chunk_size=1)

    def _finish(self, ready: list[_Ready], done, later, progress) -> None:
        """Each stepped sample's trace from its loop's buffers, judged as the one-by-one path judges it."""
        for item in ready:
            loop = item.loop
            try:
                loop._pull()  # the counters and the stop the callback left in the header
                why = _not_as_alone(loop)
                if why:
                    self.one_by_one[item.sample.index] = why
                    later.append(item.sample)
                    continue
                done[item.sample.index] = sweep.judged_row(item.sc, item.sample, loop.snapshot(loop.reason))
            except Exception as exc:
                raise _Failed(item.sample, exc) from exc
            self.batched += 1
            _tick(progress)


def _not_as_alone(loop: ClosedLoop) -> str:
    """Why the batched run may differ from the one-by-one run, or "" (then it is the same run).

    MuJoCo resets a non-finite or huge state (a warning, then the model's
    initial state), in both paths; rollout then ends the rollout, so the run
    does not reach its end. At the last step the batched path resets too,
    where the one-by-one path's closing ``mj_forward`` takes the final sample
    of the state as it is: a final sample that is the reset state, exactly,
    after one that was not, is taken for that.
    """
    if loop.reason is None and loop.k_next < loop.settings.samples:
        return "the run did not reach its end in the batch (a MuJoCo warning)"
    if loop.reason is None:
        smap, log, model = loop.smap, loop.log, loop.model
        reset = np.zeros(smap.size)
        reset[0], reset[1] = model.qpos0[smap.x_qpos], model.qpos0[smap.theta_qpos]
        state = log[:, :smap.size]
        if np.array_equal(state[-1], reset) and not np.array_equal(state[-2], reset):
            return "the final sample is MuJoCo's reset state (a MuJoCo warning at the last step)"
    return ""


class _Failed(Exception):
    def __init__(self, sample: Sample, error: BaseException):
        super().__init__(str(error))
        self.sample, self.error = sample, error


def _tick(progress) -> None:
    if progress is not None:
        progress.update(1)


def _in_order(done: dict[int, dict]) -> list[dict]:
    return [done[i] for i in sorted(done)]


def _wait(future) -> None:
    """Wait for a batch to finish stepping, through Ctrl-C too (its threads write into arrays we hold)."""
    interrupted = False
    while True:
        try:
            future.result()
            break
        except KeyboardInterrupt:
            interrupted = True
    if interrupted:
        raise KeyboardInterrupt


def batched_sweep(scenario: str, plant_ref: str | Plant, duration: float | None, threads: int | None = None) \
        -> BatchedSweep | str:
    """The batched runner of the named scenario's samples (its first variant), or why they cannot run batched.

    Not batched: a scenario whose controller or estimator has no linear
    program (swing-up, the nonlinear observer, a user's own ``step``), a
    Python loop asked for (``INVPEND_PYTHON_LOOP=1``), or no compiled
    callback (numba missing).
    """
    from invpend import compiled, kernels

    if os.environ.get(PYTHON_LOOP, "") not in ("", "0"):
        return f"the Python loop was asked for ({PYTHON_LOOP}=1)"
    sc, nominal = sweep.scenario_for_samples(scenario, duration), sweep._plant(plant_ref)
    runner = BatchedSweep(sc, nominal, default_threads() if threads is None else threads)
    try:
        compiled.programs(*runner._design(sc, runner._limit(sc, nominal)))
        kernels.require()
    except compiled.Unavailable as why:
        return str(why)
    return runner
