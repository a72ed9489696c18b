"""The kernel's specialisation: integer reads become constants, the branches they decide go, floats stay as written."""

import numpy as np

from invpend import kernels, load_plant, sim
from invpend.recipes import LQR
from invpend.sensors import Sensors
from invpend.specialise import specialise

SOURCE = '''
def control(H, P, x):
    kind, n = H[H_CTRL], H[H_NE]
    if kind == C_CONSTANT:
        return P[0]
    if kind == C_FEEDBACK and n > 0:
        return P[1] - 0.1 * x[n - 1]
    return P[2] * 0.5 if H[H_AW] or n == 3 else P[3]
'''
CONSTANTS = {"C_CONSTANT": 0, "C_FEEDBACK": 1}


def _run(text, **names):
    scope = dict(names)
    exec(text, scope)
    return scope["control"]


def test_a_read_decides_its_branches_and_the_rest_is_dropped():
    text = specialise(SOURCE, {"H_CTRL": 1, "H_NE": 4, "H_AW": 0}, CONSTANTS)
    assert "kind" not in text and "C_CONSTANT" not in text and "H[" not in text
    assert text.count("return") == 1 and "P[1] - 0.1 * x[4 - 1]" in text
    assert "P[0]" not in text and "P[2]" not in text


def test_a_read_left_out_stays_a_run_time_read():
    text = specialise(SOURCE, {"H_CTRL": 2, "H_NE": 4}, CONSTANTS)
    assert "H[H_AW]" in text and "P[0]" not in text and "P[1]" not in text
    P = np.array([0.0, 0.0, 8.0, 3.0])
    fn = _run(text, H_AW=0)
    assert fn(np.array([1, 0]), P, None) == 4.0 and fn(np.array([0, 0]), P, None) == 3.0


def test_floating_point_is_left_as_written():
    text = specialise("def f(x):\n    a = 0.1 + 0.2\n    return x * a if 1 == 1 else x\n", {}, {})
    assert "0.1 + 0.2" in text and "if" not in text


def test_each_configuration_gets_a_kernel_without_the_others_code():
    plant = load_plant("quanser_ip01")
    settings = sim.LoopSettings.checked(plant, duration=0.1, control_period=1e-3, timestep=None, input_limit=None,
                                        delay=0.0, disturbances=(), stop=sim.StopRules())
    loop = sim.ClosedLoop(plant, LQR(r=0.1)(plant, 1e-3, 6.0), None, Sensors(), None, settings,
                          x0=[0, 0.05, 0, 0], seed=0, compiled=True)
    run = loop._compiled_run()
    text = kernels.kernel_source(run.shape)
    sample = text[text.index("def _sample"):text.index("def _physics_step")]
    assert "_read(" not in sample  # ideal sensors: no readout
    estimate = text[text.index("def _estimate"):text.index("def _control")]
    assert "_observe(" not in estimate and "xh[0], xh[1], xh[2], xh[3] = (x, th, xd, td)" in estimate
    control = text[text.index("def _control"):text.index("def _stop")]
    assert control.count("return") == 1 and "_dot(P, 11 + 2, xh, 4)" in control
