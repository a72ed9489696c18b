"""The delay margin of a sampled state-feedback loop on the filtered derivative, predicted from its linear model.

The loop of ``sampling_and_delay``: the plant's discrete model at the
control period dt (``x[k+1] = F·x + G·u``, the measured ``y = [x, θ]``),
velocities by the ramp-invariant filtered derivative of
:class:`invpend.estimators.DirtyDerivative`, ``D(z) = (1 − W(z))/τ`` with
``W(z) = (b0 + b1·z⁻¹)/(1 − a·z⁻¹)``, and ``u = −K·x̂``. Broken at the
plant's input, its loop gain is::

    L(z) = (K_x + K_ẋ·D(z))·P_x(z) + (K_θ + K_θ̇·D(z))·P_θ(z),   P(z) = C·(zI − F)⁻¹·G,

evaluated on the unit circle from the state-space model (no polynomials: a
1 kHz model's poles sit within 1e-2 of z = 1, where polynomial forms lose
their digits) and handed to python-control's ``stability_margins`` as
frequency-response data. A pure delay adds phase −ω·T and leaves |L|
alone, so the loop stays stable for every delay below the least of
``PM_i / ω_i`` over the gain crossovers ω_i with phase margins PM_i [rad]:
that is the predicted delay margin [s]. The model is the one MuJoCo runs,
linearised (with the winding's current as a fifth state when the plant has
an inductance; K acts on the first four): the input clamp, the sensors'
quantisation and dry friction are left out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from invpend.estimators import ramp_coefficients
from invpend.model import linearize_discrete
from invpend.params import Plant

__all__ = ["DelayMargin", "delay_margin"]


@dataclass(frozen=True)
class DelayMargin:
    """The predicted delay margin and where it comes from.

    Attributes:
        margin: the largest pure input delay the linear loop tolerates [s].
        crossover: the gain crossover that sets it [rad/s].
        phase_margin: the phase margin there [deg].
    """

    margin: float
    crossover: float
    phase_margin: float


def delay_margin(plant: Plant, K, tau: float, dt: float, points: int = 8000) -> DelayMargin:
    """The delay margin of ``u = −K·x̂`` with the filtered derivative of time constant ``tau`` [s] at period ``dt``.

    Raises:
        ValueError: the loop has no gain crossover (|L| never crosses 1).
    """
    import control  # python-control: this is a design-time analysis

    F, G = linearize_discrete(plant, dt, "upright")  # the plant as simulated, its winding included
    eye = np.eye(len(F))
    K = np.ravel(K)[:4]
    a, b0, b1 = ramp_coefficients(tau, dt)
    omega = np.logspace(-3, np.log10(np.pi / dt) - 0.01, points)
    response = np.empty(points, complex)
    for i, w in enumerate(omega):
        z = np.exp(1j * w * dt)
        P = np.linalg.solve(z * eye - F, G)[:2, 0]
        D = (1 - (b0 + b1 / z) / (1 - a / z)) / tau
        response[i] = (K[0] + K[2] * D) * P[0] + (K[1] + K[3] * D) * P[1]
    _, pm, _, _, wgc, _ = control.stability_margins(control.frd(response, omega), returnall=True)
    pm, wgc = np.atleast_1d(pm), np.atleast_1d(wgc)
    if not len(wgc):
        raise ValueError("the loop gain never crosses 1: no delay margin")
    margins = np.deg2rad(pm) / wgc
    i = int(np.argmin(margins))
    return DelayMargin(float(margins[i]), float(wgc[i]), float(pm[i]))
