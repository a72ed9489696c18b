"""Sensors: cart position and pendulum angle as a real rig measures them.

Each channel adds an offset and seeded Gaussian noise to the true value,
then quantises it (encoder counts, or an ADC of n bits over a range, which
also clips). Noise comes only from the ``numpy.random.Generator`` given to
:meth:`Sensors.start`; the same seed gives bit-identical measurements.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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

    def read(self, value: float, noise: float) -> float:
        v = value + self.offset + noise
        if self.low is not None and v < self.low:
            v = self.low
        elif self.high is not None and v > self.high:
            v = self.high
        if self.quantum:
            v = round(v / self.quantum) * self.quantum
        return v


def ideal() -> Channel:
    """A perfect channel: no noise, offset or quantisation."""
    return Channel()


def encoder(counts_per_unit: float, *, noise_std: float = 0.0, offset: float = 0.0) -> Channel:
    """An incremental encoder: ``counts_per_unit`` counts per metre or per radian."""
    return Channel(noise_std=noise_std, offset=offset, quantum=1.0 / counts_per_unit)


def adc(bits: int, low: float, high: float, *, noise_std: float = 0.0, offset: float = 0.0) -> Channel:
    """A potentiometer read by an ADC of ``bits`` bits spanning ``[low, high]`` [unit]."""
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

    def start(self, rng: np.random.Generator, samples: int) -> Readout:
        """A readout for one run of ``samples`` samples, its noise drawn from ``rng``."""
        std = (self.position.noise_std, self.angle.noise_std)
        if any(std):
            noise = rng.standard_normal((samples, 2)) * std
            return Readout(self, noise[:, 0].tolist(), noise[:, 1].tolist())
        return Readout(self, [0.0] * samples, [0.0] * samples)


class Readout:
    """The sensors during one run: the noise of every sample is drawn up front."""

    def __init__(self, sensors: Sensors, noise_x: list[float], noise_theta: list[float]):
        self._position, self._angle = sensors.position, sensors.angle
        self._noise_x, self._noise_theta = noise_x, noise_theta
        self.ideal = sensors.position == Channel() and sensors.angle == Channel()
        """True when the readings are the true values (the loop then skips :meth:`measure`)."""

    def measure(self, k: int, x: float, theta: float, out: list) -> list:
        """Sample ``k``'s reading of the true cart position and angle, into ``out``."""
        out[0] = self._position.read(x, self._noise_x[k])
        out[1] = self._angle.read(theta, self._noise_theta[k])
        return out
