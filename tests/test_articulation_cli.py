"""``doorlog fit``, ``prior`` and ``map`` through the real entry point (the ``cli`` fixture)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd

from doorlog.articulation import simulate as sim
from doorlog.articulation.select import fit_all


def _save(path, pts, extra_cols=0):
    cols = np.hstack([pts, np.ones((len(pts), extra_cols)) * 7.0]) if extra_cols else pts
    np.savetxt(path, cols)
    return str(path)


def test_fit_json_one_array_in_input_order(cli, tmp_path):
    rng = np.random.default_rng(0)
    arc = sim.revolute(60, 0.45, 1.2, 0.003, rng=rng).positions
    line = sim.prismatic(60, 0.4, 0.003, rng=rng).positions
    f1 = _save(tmp_path / "arc.log", arc, extra_cols=2)  # x y z w h
    f2 = tmp_path / "line.bin"  # Parquet with an odd suffix
    pd.DataFrame(line, columns=["x", "y", "z"]).to_parquet(f2)
    code, out, err = cli("fit", "--json", f1, str(f2))
    assert code == 0, err
    data = json.loads(out)
    assert [d["file"] for d in data] == [f1, str(f2)]
    assert [d["model"] for d in data] == ["revolute", "prismatic"]
    for d in data:
        assert set(d) >= {"file", "n", "model", "posterior", "bic", "params"}
        assert set(d["posterior"]) == {"rigid", "prismatic", "revolute"}
        assert abs(sum(d["posterior"].values()) - 1) < 1e-9
    assert abs(data[0]["params"]["radius"] - 0.45) < 0.01
    assert {"center", "axis"} <= set(data[0]["params"])
    assert {"origin", "direction"} <= set(data[1]["params"])
    # Same numbers as the library with the same settings.
    assert data[0]["bic"]["revolute"] == fit_all(arc).bic["revolute"]
    # --sigma changes the likelihood.
    code, out2, _ = cli("fit", "--json", "--sigma", "0.02", f1)
    assert json.loads(out2)[0]["bic"] != data[0]["bic"]


def test_fit_bad_inputs(cli, tmp_path):
    bad = tmp_path / "bad.txt"
    bad.write_text("1 2\n")
    code, out, err = cli("fit", "--json", str(bad))
    assert code == 3 and "bad.txt:1" in err and "Traceback" not in err and out == ""
    same = _save(tmp_path / "same.txt", np.tile([1.0, 2.0, 3.0], (5, 1)))
    code, out, err = cli("fit", "--json", same)
    assert code == 0 and json.loads(out)[0]["model"] == "rigid" and "warning" in err
    code, out, err = cli("fit", str(tmp_path / "missing.txt"))
    assert code == 3 and "no such file" in err


def test_prior_build_and_eval(cli, tmp_path):
    rng = np.random.default_rng(1)
    files = []
    for i in range(3):
        s = sim.door_in_handle_frame(60, 0.6, np.pi / 2, 0.004, True, rng)
        files.append(_save(tmp_path / f"d{i}.log", s.positions + [1.0, 2.0, 0.5 * i]))
    store = tmp_path / "prior.parquet"
    code, out, err = cli("prior", "build", "--store", str(store), "--class", "door", *files[:2])
    assert code == 0, err
    assert "new entry 0" in out and "merged into entry 0" in out
    code, out, err = cli("prior", "eval", "--store", str(store), "--json", files[2])
    assert code == 0, err
    res = json.loads(out)[0]
    assert res["model_prior"][-1] == "revolute" and any(res["merged"])
    code, out, err = cli("prior", "build", "--store", str(store), "--class", "door", "--json",
                         files[2])  # fmt: skip
    assert code == 0, err
    built = json.loads(out)
    assert built["files"][0]["merged"] and built["class_entries"] == built["entries"] == 1
    code, _, err = cli("prior", "build", "--store", str(store), "--class", "garage", files[0])
    assert code == 3 and "door class" in err


def test_map_commands(cli, tmp_path):
    rng = np.random.default_rng(2)
    s = sim.door_in_handle_frame(60, 0.5, np.pi / 2, 0.003, True, rng)
    f = _save(tmp_path / "door.log", s.positions + [3.0, 0.0, 1.0])
    m = str(tmp_path / "map.parquet")
    code, out, err = cli("map", "add", f, "--map", m, "--class", "door", "--id", "kitchen")
    assert code == 0, err
    assert "kitchen" in out
    code, out, err = cli("map", "add", f, "--map", m, "--class", "door", "--json")  # a revisit
    assert code == 0, err
    added = json.loads(out)
    assert (added["door_id"], added["visits"], added["doors"]) == ("kitchen", 2, 1)
    code, out, _ = cli("map", "show", "--map", m, "--json")
    shown = json.loads(out)
    assert shown[0]["door_id"] == "kitchen" and shown[0]["model"] == "revolute"
    code, out, _ = cli("map", "lookup", "--map", m, "--pose", "3.05,0,1", "--json")
    assert json.loads(out)["door_id"] == "kitchen"
    plan_file = tmp_path / "plan.txt"
    code, out, err = cli(
        "map",
        "plan",
        "--map",
        m,
        "--pose",
        "3,0,1",
        "--steps",
        "6",
        "--out",
        str(plan_file),
        "--json",
    )
    assert code == 0, err
    plan = json.loads(out)
    assert len(plan["positions"]) == 6
    assert np.allclose(np.loadtxt(plan_file), plan["positions"], atol=1e-6)
    code, _, err = cli("map", "lookup", "--map", m, "--pose", "1,2")
    assert code == 3 and "pose" in err


def test_help_texts(cli):
    for args in (("fit", "--help"), ("prior", "build", "--help"), ("map", "plan", "--help")):
        code, out, _ = cli(*args)
        assert code == 0 and "Usage" in out


def test_fit_with_orientations(cli, tmp_path):
    s = sim.revolute(50, 0.5, 0.6, 0.003, orientation_noise=0.02, rng=np.random.default_rng(3))
    f = tmp_path / "door_q.txt"
    np.savetxt(f, np.hstack([s.positions, s.orientations]))
    code, out, err = cli("fit", "--json", "--orientation", str(f))
    assert code == 0, err
    d = json.loads(out)[0]
    assert d["model"] == "revolute" and len(d["params"]["orientation"]) == 4
    code, out, _ = cli("fit", "--json", str(f))  # default: the turn scores and refines
    d = json.loads(out)[0]
    assert d["refined"]["by"] == "hand_orientation" and "turn_loglik" in d["terms"]["revolute"]
    code, out, _ = cli("fit", "--json", "--no-orientation", str(f))  # positions only
    d = json.loads(out)[0]
    assert "orientation" not in d["params"] and d["refined"] == {}
    assert "turn_loglik" not in d["terms"]["revolute"]
