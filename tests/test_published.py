"""`invpend validate PLANT --against FILE`: published matrices against the tool's."""

import json

import numpy as np

from invpend import linearize, load_plant
from invpend.cli import main
from invpend.paths import models_dir

IFAM = str(models_dir() / "published" / "ifam_lqr.toml")


def test_seed001_publication_is_diagnosed(capsys):
    assert main(["validate", "ifam_lqr", "--against", IFAM, "--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    entries = {e["what"]: e for e in data["entries"]}
    assert "10^-7.3" in entries["B[x_dot]"]["cause"]
    assert entries["K[theta]"]["cause"].startswith("follows from B being 10^-7.8 off")
    assert entries["K[x]"]["cause"].startswith("printed as 0")
    assert entries["A[theta_dot, theta]"]["cause"] is None  # the unstable pole's term is right
    assert "damping" in entries["A[x_dot, x_dot]"]["cause"]
    # Mapped to the tool's angle: the published θ̈ per volt (+2.49e-10) becomes negative.
    assert entries["B[theta_dot]"]["published"] < 0


def test_text_report_names_causes(capsys):
    main(["validate", "ifam_lqr", "--against", IFAM])
    out = capsys.readouterr().out
    assert "force per volt: off by a factor 10^-7.3" in out and "DISAGREES with the tool in 8 entries" in out


def _write(tmp_path, A, B, state, sign, extra=""):
    def mat(M):
        return "[" + ", ".join("[" + ", ".join(repr(float(v)) for v in row) + "]" for row in M) + "]"

    path = tmp_path / "pub.toml"
    path.write_text(
        f'name = "test"\nplant = "quanser_ip01"\n[convention]\nstate = {json.dumps(state)}\ntheta_sign = {sign}\n'
        f'about = "upright"\n[published]\nA = {mat(A)}\nB = [{", ".join(repr(float(v)) for v in B)}]\n{extra}'
    )
    return path


def test_conventions_are_mapped_before_comparing(tmp_path, capsys):
    """The tool's own A, B re-ordered to [θ, x, θ̇, ẋ] with the angle flipped compare as equal."""
    A, B = linearize(load_plant("quanser_ip01"))
    order = ["theta", "x", "theta_dot", "x_dot"]
    idx = [1, 0, 3, 2]
    S = np.zeros((4, 4))
    for i, j in enumerate(idx):
        S[i, j] = -1.0 if order[i].startswith("theta") else 1.0
    path = _write(tmp_path, S @ A @ np.linalg.inv(S), S @ B[:, 0], order, -1)
    assert main(["validate", "quanser_ip01", "--against", str(path)]) == 0
    assert "the publication agrees with the tool" in capsys.readouterr().out
    # The same numbers declared with the wrong sign: the tool says the signs are flipped.
    bad = _write(tmp_path, S @ A @ np.linalg.inv(S), S @ B[:, 0], order, 1)
    assert main(["validate", "quanser_ip01", "--against", str(bad), "--json"]) == 1
    causes = [e["cause"] for e in json.loads(capsys.readouterr().out)["entries"] if e["cause"]]
    assert causes and all("sign flipped" in c for c in causes)


def test_bad_published_file_exits_2(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text('name = "x"\nplant = "quanser_ip01"\n[convention]\nstate = ["x", "x", "x", "x"]\n[published]\n')
    assert main(["validate", "quanser_ip01", "--against", str(path)]) == 2
    err = capsys.readouterr().err
    assert "convention.state" in err and err.count("\n") == 1
