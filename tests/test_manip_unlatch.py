"""Phases, unlatch attempts, push/pull and the robot handle trajectory."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from doorlog.manip.config import PhaseConfig, UnlatchConfig
from doorlog.manip.phases import find_phases, opening_start
from doorlog.manip.unlatch import find_attempts, mechanism_of, push_or_pull

S = 1_000_000_000


def rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def test_phases_from_hand_joint():
    t = np.arange(0, 10, 0.01)
    hand = np.where(t < 3, 1.0, np.where(t < 3.5, 1.0 - (t - 3) / 0.5 * 0.75, 0.25))
    hand = np.where(t >= 8, np.minimum(0.25 + (t - 8) / 0.5 * 0.75, 1.0), hand)
    ph = find_phases((t * S).astype(np.int64), hand, PhaseConfig())
    assert ph.grasp[0] == pytest.approx(3 * S, abs=0.02 * S)
    assert ph.grasp[1] == pytest.approx(3.5 * S, abs=0.02 * S)
    assert ph.release_ns == pytest.approx(8 * S, abs=0.02 * S)
    palm = np.zeros((len(t), 3))
    palm[:, 0] = np.where(t > 5, -(t - 5) * 0.1, 0.0)  # starts moving at 5 s, 1 cm after 5.1 s
    assert opening_start(
        (t * S).astype(np.int64), palm, int(3.5 * S), int(8 * S), PhaseConfig()
    ) == pytest.approx(5.1 * S, abs=0.02 * S)


def test_no_grasp():
    t = (np.arange(0, 5, 0.01) * S).astype(np.int64)
    ph = find_phases(t, np.ones(len(t)), PhaseConfig())
    assert ph.grasp is None and "no grasp" in ph.status


def _turns(segments, dt=0.01):
    """Palm roll angle and torque z from (duration, target angle, torque per rad) segments."""
    ang, tau, a = [], [], 0.0
    for dur, target, k in segments:
        n = int(dur / dt)
        seg = np.linspace(a, target, n)
        ang.append(seg)
        tau.append(k * seg)
        a = target
    ang, tau = np.concatenate(ang), np.concatenate(tau)
    t = (np.arange(len(ang)) * dt * S).astype(np.int64)
    return t, np.array([rz(x) for x in ang]), tau


def test_blocked_then_other_way_is_counterclockwise():
    cfg = UnlatchConfig()
    # +0.05 rad against a stiff stop (30 Nm/rad: 1.5 Nm > 1.2 at the end), back, then -0.7 freely
    t, rot, tau = _turns(
        [(0.5, 0.0, 0), (0.5, 0.05, 30.0), (0.5, 0.0, 30.0), (1.0, -0.7, 1.2), (1.0, -0.7, 1.2)]
    )
    att = find_attempts(t, rot, tau, 0, int(t[-1]) + 1, cfg)
    assert list(att.sign) == [1, -1]
    assert list(att.blocked) == [True, False]
    assert att.turn_rad.iloc[1] == pytest.approx(-0.7, abs=0.01)
    # the torque crossed 1.2 Nm at 0.04 rad of the first turn (30 Nm/rad)
    crossed = (att.crossed_ns.iloc[0] - att.start_ns.iloc[0]) / S
    assert crossed == pytest.approx(0.04 / 0.05 * 0.5, abs=0.03)
    assert mechanism_of(att) == "counterclockwise"


def test_free_turn_is_clockwise_and_no_turn_is_none():
    cfg = UnlatchConfig()
    t, rot, tau = _turns([(0.3, 0.0, 0), (1.0, 0.6, 1.0), (1.0, 0.6, 1.0)])
    att = find_attempts(t, rot, tau, 0, int(t[-1]) + 1, cfg)
    assert len(att) == 1 and not att.blocked.iloc[0]
    assert mechanism_of(att) == "clockwise"
    t, rot, tau = _turns([(2.0, 0.0, 0)])
    assert mechanism_of(find_attempts(t, rot, tau, 0, int(t[-1]) + 1, cfg)) == "none"


def test_every_turn_blocked_is_unknown():
    att = pd.DataFrame({"sign": [1, -1], "blocked": [True, True]})
    assert mechanism_of(att) == "unknown"


@pytest.mark.parametrize("push", [False, True])
def test_push_or_pull_from_force_z(push):
    cfg = UnlatchConfig()
    t = (np.arange(0, 6, 0.01) * S).astype(np.int64)
    fz = np.zeros(len(t))
    probe = (t >= 1 * S) & (t < 2 * S)
    opening = (t >= 2 * S) & (t < 5 * S)
    if push:
        fz[probe] = 14.0  # the pull is blocked: the door pushes the hand back
        fz[opening] = -3.0  # pushing: the door resists along -z
    else:
        fz[probe] = 3.0
        fz[opening] = 4.0
    direction, peak, mean = push_or_pull(t, fz, 1 * S, 2 * S, 5 * S, cfg)
    assert direction == ("push" if push else "pull")
    assert peak == pytest.approx(14.0 if push else 3.0)


SCENARIOS = [
    ("room-door", 3),
    ("room-door", 2),
    ("drawer", 1),
    ("cabinet-left", 1),
    ("cabinet-right", 2),
    ("refrigerator", 1),
]


@pytest.mark.parametrize("scenario,seed", SCENARIOS)
def test_simulated_sessions_against_truth(sim_log, scenario, seed):
    from doorlog.io import open_log
    from doorlog.manip.session import analyse_session
    from doorlog.sim.truth import truth_paths

    log = sim_log(scenario, seed)
    with open_log(log) as r:
        a = analyse_session(r)
    tp = truth_paths(log)
    ev = pd.read_parquet(tp["events"])
    door = pd.read_parquet(tp["doors"]).query("is_target").iloc[0]
    unl = ev[ev.event == "unlatched"]
    truth_mech = (
        "none"
        if not len(unl)
        else ("clockwise" if int(unl.value.iloc[0]) > 0 else "counterclockwise")
    )
    u = a.unlatch.iloc[0]
    assert u.mechanism == truth_mech
    assert u.direction == ("push" if door.push else "pull")
    assert u.n_blocked == int((ev.event == "unlatch_blocked").sum())
    # the grasp and the release where the truth says
    grasped = ev[ev.event == "grasped"].stamp_ns.iloc[0]
    assert abs(int(u.grasp_ns) - grasped) < 0.1 * S
    assert abs(int(u.release_ns) - ev[ev.event == "release"].stamp_ns.iloc[0]) < 0.1 * S
    # the handle while held, against the true handle trajectory: < 1 cm RMS
    truth = pd.read_parquet(tp["trajectory"]).set_index("stamp_ns").loc[a.trajectory.stamp_ns]
    err = np.linalg.norm(
        a.trajectory[["x", "y", "z"]].to_numpy()
        - truth[["handle_x", "handle_y", "handle_z"]].to_numpy(),
        axis=1,
    )
    assert np.sqrt(np.mean(err**2)) < 0.01
    # FK of the logged joints and odometry agrees with the TF the log carries
    assert np.nanmedian(a.trajectory.fk_tf_error_m) < 1e-4
    assert np.nanpercentile(a.trajectory.fk_tf_error_m, 99) < 1e-3


def test_missing_wrench_and_no_grasp_give_status(sim_log, tmp_path):
    from doorlog.config import LogConfig, TopicConfig
    from doorlog.manip.stage import run_trajectories, run_unlatch

    log = sim_log("drawer", 1)
    cfg = LogConfig(topics=TopicConfig(wrench=["/no/wrench"]))
    res = run_unlatch(log, tmp_path / "a", cfg)
    assert res.summary["status"] == "no wrench topic"
    assert any("wrist wrench" in w for w in res.warnings)
    # a human demo has no grasp by the robot: without grasp-stage output, a clear error
    from doorlog.errors import DoorlogError

    with pytest.raises(DoorlogError, match="grasp"):
        run_trajectories(sim_log("human-demo", 1), tmp_path / "b")


def test_a_stream_not_asked_for_is_not_reported_missing(tmp_path):
    """The recording reads joints and odometry only (no wrench): no "no wrist wrench" warning;
    a configured topic that is absent still warns."""
    import dataclasses

    from logfactory import write_ros1_bag

    from doorlog.config import TopicConfig
    from doorlog.io import open_log
    from doorlog.manip.signals import read_signals

    write_ros1_bag(tmp_path / "a.bag")
    with open_log(tmp_path / "a.bag") as r:
        sig = read_signals(r, dataclasses.replace(TopicConfig(), wrench=[]))
        assert sig.wrench is None and sig.joints is not None
        assert not [w for w in r.warnings if "wrench" in w]
    with open_log(tmp_path / "a.bag") as r:
        read_signals(r, dataclasses.replace(TopicConfig(), wrench=["/no/such/wrench"]))
        assert "no wrist wrench topic in log" in r.warnings
