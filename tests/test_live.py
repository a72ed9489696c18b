"""Watching live: streaming to a running Rerun viewer or server, real-time pacing, MuJoCo's viewer."""

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import textwrap
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from invpend import load_plant
from invpend.cli import main
from invpend.recipes import LQR
from invpend.sim import paced, run

RERUN = shutil.which("rerun", path=f"{sys.prefix}/bin")
INVPEND = shutil.which("invpend", path=f"{sys.prefix}/bin")
QUIET = {**os.environ, "CI": "1", "RERUN_ANALYTICS": "0"}  # rerun's CLI sends no analytics on CI


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_listening(port: int, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
            return
        except OSError:
            time.sleep(0.1)
    raise AssertionError(f"nothing listening on port {port} after {timeout} s")


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # what `rerun --save` writes
def test_connect_streams_to_a_running_server_what_the_file_holds(tmp_path):
    """A headless Rerun server (`rerun --port P --save FILE`) receives the run: the same entity paths and
    sample counts as the .rrd the same command writes."""
    from invpend.record import read_labels, read_series

    port, received = _free_port(), tmp_path / "received.rrd"
    server = subprocess.Popen([RERUN, "--port", str(port), "--save", str(received)], env=QUIET,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_listening(port)
        url = f"rerun+http://127.0.0.1:{port}/proxy"
        assert main(["run", "pole_placement", "--connect", url, "--rrd", str(tmp_path / "pp.rrd"), "-q"]) == 0
    finally:
        time.sleep(0.5)
        server.send_signal(signal.SIGINT)
        server.wait(timeout=20)
    streamed, written = read_series(received), read_series(tmp_path / "pp.rrd")
    assert set(streamed) == set(written) and len(written) >= 7
    assert {e: len(t) for e, (t, _) in streamed.items()} == {e: len(t) for e, (t, _) in written.items()}
    assert all(np.array_equal(streamed[e][1], written[e][1]) for e in written)
    assert read_labels(received) == read_labels(tmp_path / "pp.rrd")


def test_connect_to_nothing_is_one_line(capsys):
    port = _free_port()
    assert main(["run", "pole_placement", "--connect", f"rerun+http://127.0.0.1:{port}/proxy"]) == 2
    assert capsys.readouterr().err == (
        f"invpend: error: --connect rerun+http://127.0.0.1:{port}/proxy: no Rerun viewer or server is listening at "
        f"127.0.0.1:{port} (Connection refused); start one with `rerun` or use --spawn\n")
    for bad in ("localhost:9876", "rerun+http://127.0.0.1:99999/proxy", "rerun+http://127.0.0.1:abc/proxy"):
        assert main(["run", "pole_placement", "--connect", bad]) == 2
        assert capsys.readouterr().err == (f"invpend: error: --connect {bad}: expected a Rerun gRPC URL such as "
                                           "rerun+http://127.0.0.1:9876/proxy\n")


def test_realtime_takes_the_simulated_time_and_keeps_the_trace():
    plant = load_plant("quanser_ip01")
    controller = LQR(r=0.1)(plant, 1e-3, plant.input_limit)
    free = run(plant, controller, x0=[0, 0.05, 0, 0], duration=2.0)
    start = time.perf_counter()
    paced_run = run(plant, controller, x0=[0, 0.05, 0, 0], duration=2.0, between=paced())
    wall = time.perf_counter() - start
    assert 2.0 <= wall <= 2.3, wall
    assert np.array_equal(paced_run.state, free.state) and np.array_equal(paced_run.u_applied, free.u_applied)


def test_serve_hosts_a_web_viewer_until_ctrl_c():
    """`run --serve` prints the web viewer's address, which answers, and keeps serving until Ctrl-C (exit 0)."""
    busy = [p for p in (9876, 9090) if socket.socket().connect_ex(("127.0.0.1", p)) == 0]
    if busy:
        pytest.skip(f"ports {busy} are taken on this machine")
    proc = subprocess.Popen([INVPEND, "run", "pole_placement", "--duration", "2", "--serve", "-q"], env=QUIET,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        lines = []
        while not any(line.startswith("serving the run") for line in lines):
            line = proc.stdout.readline()
            assert line, (lines, proc.stderr.read())
            lines.append(line.strip())
        address = next(line.split(" at ", 1)[1] for line in lines if line.startswith("serving a web viewer at"))
        assert address.startswith("http://localhost:9090/?url=rerun%2Bhttp")
        with urllib.request.urlopen(address, timeout=10) as page:
            assert page.status == 200 and b"<html" in page.read(2000).lower()
        _wait_listening(9876)
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=20)
    assert proc.returncode == 1 and "Traceback" not in err  # 2 s is too short for the spec: verdict FAIL


def test_serve_on_a_taken_port_is_one_line(capsys):
    """Rerun only logs a port it cannot listen on: the tool checks first and says so (exit 2)."""
    with socket.socket() as taken:
        taken.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            taken.bind(("0.0.0.0", 9876))
            taken.listen()
        except OSError:
            pass  # taken already by something else: the same answer is expected
        assert main(["run", "pole_placement", "--duration", "1", "--serve"]) == 2
    assert capsys.readouterr().err.startswith("invpend: error: --serve: port 9876 on this machine is taken")


XVFB = shutil.which("Xvfb")
NO_XVFB = "needs Xvfb (Debian: xvfb libgl1-mesa-dri mesa-vulkan-drivers; .ci/run installs them)"

VIEW_SCRIPT = textwrap.dedent("""
    import json, sys
    import mujoco, mujoco.viewer
    import numpy as np
    from invpend import load_plant
    from invpend.catalogue import load_scenario
    from invpend.viewer import view

    plant = load_plant("quanser_ip01")
    handles, shots, seen = [], [], {}

    def launch(model, data, **kw):
        seen.update(cart=float(model.body("cart").mass[0]), pendulum=float(model.body("pendulum").mass[0]),
                    gear=float(model.actuator("drive").gear[0]))
        handles.append(mujoco.viewer.launch_passive(model, data, **kw))
        return handles[-1]

    def push(t, model, data):  # what Ctrl + drag does: a force on the pendulum in data.xfrc_applied
        if 2.0 <= t < 2.05:
            data.xfrc_applied[model.body("pendulum").id, 0] = 0.5

    def frame(handle, model, data):
        if not shots and data.time >= 2.1:
            renderer = mujoco.Renderer(model, 240, 320)
            renderer.update_scene(data, camera=handle.cam)
            shots.append(renderer.render().copy())
            renderer.close()

    trace = view(plant, load_scenario("pole_placement"), duration=6.0, push=push, on_frame=frame, launch=launch)
    image = shots[0]
    lit = np.abs(image.astype(int) - image[0, 0].astype(int)).sum(axis=2) > 30
    kick = np.abs(trace.state[2000:3000, 1]).max()
    print(json.dumps({**seen, "stop": trace.stop_reason, "samples": len(trace), "kick": float(kick),
                      "final_theta": float(trace.state[-1, 1]), "final_x": float(trace.state[-1, 0]),
                      "open_after": handles[0].is_running(), "lit_middle": float(lit[60:180, 80:240].mean())}))
""")


@pytest.mark.skipif(XVFB is None, reason=NO_XVFB)
def test_view_runs_the_controller_in_the_viewer_and_it_answers_a_push(tmp_path):
    """Under Xvfb: the viewer opens the plant file's model, the controller balances through a shove applied
    as the mouse's is (xfrc_applied), the viewer closes cleanly, and a screenshot shows the rig."""
    display = f":{100 + os.getpid() % 800}"
    xvfb = subprocess.Popen([XVFB, display, "-screen", "0", "1024x768x24"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 10
        while not os.path.exists(f"/tmp/.X11-unix/X{display[1:]}") and time.monotonic() < deadline:
            time.sleep(0.1)
        script = tmp_path / "view.py"
        script.write_text(VIEW_SCRIPT)
        done = subprocess.run([sys.executable, str(script)], env={**QUIET, "DISPLAY": display}, capture_output=True,
                              text=True, timeout=120)
    finally:
        xvfb.terminate()
        xvfb.wait(timeout=10)
    assert done.returncode == 0, done.stderr
    seen = json.loads(done.stdout.strip().splitlines()[-1])
    plant = load_plant("quanser_ip01")
    assert (seen["cart"], seen["pendulum"]) == (plant.cart.mass, plant.pendulum.mass)
    assert seen["gear"] == pytest.approx(plant.motor.gear_ratio / plant.motor.pinion_radius)
    assert seen["stop"] is None and seen["samples"] == 6001  # ran to the end
    assert seen["kick"] > 0.02  # the push moved the pendulum ...
    assert abs(seen["final_theta"]) < 0.005 and abs(seen["final_x"] - 0.3) < 0.02  # ... and it recovered
    assert seen["open_after"] is False  # closed when the run ended
    assert seen["lit_middle"] > 0.005  # the rig is drawn in the middle of the picture


def test_the_lab_notebook_runs_and_shows_a_figure_and_the_viewer(tmp_path):
    """examples/lab.ipynb, outputs cleared in the repo, executed headless as a reader would run it."""
    import nbclient
    import nbformat

    path = Path(__file__).parent.parent / "examples" / "lab.ipynb"
    notebook = nbformat.read(path, as_version=4)
    assert all(not cell.get("outputs") and cell.get("execution_count") is None
               for cell in notebook.cells if cell.cell_type == "code")
    nbclient.NotebookClient(notebook, timeout=120, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}}).execute()
    outputs = [o for cell in notebook.cells if cell.cell_type == "code" for o in cell.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    text = "".join(o.get("text", "") for o in outputs)
    assert "models agree and the plant is controllable: True" in text and "verdict: PASS" in text
    kinds = {kind for o in outputs for kind in o.get("data", {})}
    assert {"image/png", "application/vnd.jupyter.widget-view+json"} <= kinds
    assert (tmp_path / "lab.rrd").exists()


@pytest.mark.skipif(XVFB is None, reason=NO_XVFB)
def test_spawn_starts_a_viewer_and_streams_to_it(tmp_path):
    """`run --spawn` starts the Rerun viewer (the one rerun-sdk installs beside this Python), which listens on
    9876 and stays open, and the run ends as without it (what a stream carries is checked above against a
    headless server)."""
    if socket.socket().connect_ex(("127.0.0.1", 9876)) == 0:
        pytest.skip("port 9876 is taken on this machine")
    display = f":{100 + (os.getpid() + 1) % 800}"
    xvfb = subprocess.Popen([XVFB, display, "-screen", "0", "1024x768x24"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        time.sleep(1)
        out, err = tmp_path / "out.txt", tmp_path / "err.txt"
        with open(out, "w") as stdout, open(err, "w") as stderr:  # files: the viewer inherits them and lives on
            code = subprocess.Popen([INVPEND, "run", "pole_placement", "--duration", "1", "--spawn", "-q"],
                                    env={**QUIET, "DISPLAY": display}, stdout=stdout, stderr=stderr).wait(60)
        assert code == 1 and out.read_text() == "verdict: FAIL\n", err.read_text()
        _wait_listening(9876)  # the viewer, still open for the user
    finally:
        subprocess.run(["pkill", "-f", "rerun --port=9876"], check=False)
        xvfb.terminate()
        xvfb.wait(timeout=10)
