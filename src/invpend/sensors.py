"""Sensors: cart position and pendulum angle as a real rig measures them.

Each channel adds an offset and seeded Gaussian noise to the true value,
then quantises it (encoder counts, or an ADC of n bits over a range, which
also clips). Noise comes only from the ``numpy.random.Generator`` given to
:meth:`Sensors.start`; the same seed gives bit-identical measurements.
"""

from __future__ import annotations

import functools
import math
import numbers
from dataclasses import dataclass

import numpy as np

from invpend.errors import InvpendError

__all__ = ["Channel", "Readout", "Sensors", "adc", "encoder", "ideal"]


@dataclass(frozen=True)
class Channel:
    """One measured quantity.

    Attributes:
        noise_std: standard deviation of additive Gaussian noise [unit].
        offset: constant bias [unit].
        quantum: resolution [unit per count]; 0 for none.
        low, high: measurable range [unit] (values outside are clipped), or None.
    """

    noise_std: float = 0.0
    offset: float = 0.0
    quantum: float = 0.0
    low: float | None = None
    high: float | None = None

    def __post_init__(self):
        for name in ("noise_std", "offset", "quantum", "low", "high"):
            value = getattr(self, name)
            if value is None and name in ("low", "high"):
                continue
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
                raise InvpendError(f"sensor channel: {name} must be a finite number, got {value!r}")
        if self.low is not None and self.high is not None and not self.low < self.high:
            raise InvpendError(f"sensor channel: the range must have low < high, got [{self.low:g}, {self.high:g}]")
        if self.noise_std < 0 or self.quantum < 0:
            raise InvpendError(f"sensor channel: noise_std and quantum must be >= 0, got {self.noise_std:g} and "
                               f"{self.quantum:g}")

    def read(self, value: float, noise: float) -> float:
        v = value + self.offset + noise
        if self.low is not None and v < self.low:
            v = self.low
        elif self.high is not None and v > self.high:
            v = self.high
        if self.quantum:
            v = round(v / self.quantum) * self.quantum
        return v


_IDEAL = Channel()


def ideal() -> Channel:
    """A perfect channel: no noise, offset or quantisation."""
    return Channel()


def encoder(counts_per_unit: float, *, noise_std: float = 0.0, offset: float = 0.0) -> Channel:
    """An incremental encoder: ``counts_per_unit`` counts per metre or per radian."""
    if isinstance(counts_per_unit, bool) or not isinstance(counts_per_unit, numbers.Real) \
            or not math.isfinite(counts_per_unit) or counts_per_unit <= 0:
        raise InvpendError(f"encoder: counts_per_unit must be a finite number > 0, got {counts_per_unit!r}")
    return Channel(noise_std=noise_std, offset=offset, quantum=1.0 / counts_per_unit)


def adc(bits: int, low: float, high: float, *, noise_std: float = 0.0, offset: float = 0.0) -> Channel:
    """A potentiometer read by an ADC of ``bits`` bits spanning ``[low, high]`` [unit]."""
    if isinstance(bits, bool) or not isinstance(bits, (int, np.integer)) or not 1 <= bits <= 32:
        raise InvpendError(f"adc: bits must be a whole number in 1..32, got {bits!r}")
    return Channel(noise_std=noise_std, offset=offset, quantum=(high - low) / 2**bits, low=low, high=high)


@dataclass(frozen=True)
class Sensors:
    """The two measured outputs, ``y = [x, θ]`` [m, rad].

    Attributes:
        position: the cart position channel.
        angle: the pendulum angle channel.
    """

    position: Channel = Channel()
    angle: Channel = Channel()

    def __post_init__(self):
        for name in ("position", "angle"):
            channel = getattr(self, name)
            if not isinstance(channel, Channel):
                raise InvpendError(f"Sensors({name}=...): got {type(channel).__name__} {channel!r:.40}; give a "
                                   "Channel, e.g. invpend.sensors.adc(12, low, high, noise_std=...) or Channel()")

    def start(self, rng: np.random.Generator, samples: int) -> Readout:
        """A readout for one run of ``samples`` samples, its noise drawn from ``rng``."""
        std = (self.position.noise_std, self.angle.noise_std)
        if not any(std):
            return Readout(self, _no_noise(samples))
        noise = rng.standard_normal((samples, 2))
        for column, scale in enumerate(std):  # in place, a column at a time: the same products as `* std`, a
            noise[:, column] *= scale        # fifth of the time (numpy's broadcast loops over rows of two)
        return Readout(self, noise)


@functools.lru_cache(maxsize=4)
def _no_noise(samples: int) -> np.ndarray:
    """Zeros of shape (samples, 2), read-only and shared by the runs of that length: a sweep's thousand samples
    on noise-free sensors need one, not a thousand (the loops only read it)."""
    zeros = np.zeros((samples, 2))
    zeros.flags.writeable = False
    return zeros


class Readout:
    """The sensors during one run: the noise of every sample is drawn up front.

    Attributes:
        channels: the position and angle channels.
        noise: the noise of every sample, (samples, 2) [m, rad], read-only
            (the compiled loop reads it from here).
        ideal: True when the readings are the true values (the loop then skips :meth:`measure`).
    """

    def __init__(self, sensors: Sensors, noise: np.ndarray):
        self._position, self._angle = sensors.position, sensors.angle
        self.channels = (sensors.position, sensors.angle)
        self.noise = np.ascontiguousarray(noise, dtype=float)
        self.noise.flags.writeable = False
        self.ideal = sensors.position == _IDEAL and sensors.angle == _IDEAL

    def measure(self, k: int, x: float, theta: float, out: list) -> list:
        """Sample ``k``'s reading of the true cart position and angle, into ``out``."""
        # The first call makes the noise Python floats (fast to index at 1 kHz) and puts the
        # plain reader in its place; a run on the compiled loop never needs them.
        self._noise_x, self._noise_theta = self.noise[:, 0].tolist(), self.noise[:, 1].tolist()
        self.measure = self._measure
        return self._measure(k, x, theta, out)

    def _measure(self, k: int, x: float, theta: float, out: list) -> list:
        out[0] = self._position.read(x, self._noise_x[k])
        out[1] = self._angle.read(theta, self._noise_theta[k])
        return out
