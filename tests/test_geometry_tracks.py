"""Handle tracks: one per physical handle, through a door's motion hidden by the robot's hand."""

from __future__ import annotations

import numpy as np

from doorlog.geometry.tracks import associate

GATE = 0.1


def _opening(n_seen: int = 5, n_hidden: int = 12):
    """A handle seen closed, hidden while the hand carries it 60 cm along an arc, seen open; and a
    second handle 30 cm beside it, seen throughout. Returns stamps, positions, the grip points."""
    closed, radius = np.array([2.0, 0.0, 0.8]), 0.6
    hinge = closed + [0.0, radius, 0.0]

    def on_arc(a: float) -> np.ndarray:
        return hinge + radius * np.array([-np.sin(a), -np.cos(a), 0.0])

    angles = np.r_[np.zeros(n_seen), np.linspace(0.0, 1.0, n_hidden), np.ones(n_seen)]
    other = np.array([2.0, -0.3, 0.8])
    stamps, pos, grip_t, grip = [], [], [], []
    for k, a in enumerate(angles):
        hidden = n_seen <= k < n_seen + n_hidden
        if not hidden:
            stamps.append(k)
            pos.append(on_arc(a))
        stamps.append(k)
        pos.append(other)
        grip_t.append(k)  # the hand: far until it reaches the handle, then on it
        grip.append(on_arc(a) if k >= n_seen - 1 else closed + [-0.5, 0.0, 0.0])
    return np.array(stamps), np.array(pos), (np.array(grip_t), np.array(grip))


def test_a_carried_handle_keeps_its_track():
    stamps, pos, carrier = _opening()
    valid = np.ones(len(stamps), bool)
    ids = associate(stamps, pos, valid, GATE, carrier)
    moving = np.linalg.norm(pos - [2.0, -0.3, 0.8], axis=1) > 1e-9
    assert len(set(ids[moving])) == 1 and len(set(ids[~moving])) == 1
    assert set(ids[moving]) != set(ids[~moving])
    # without the hand the opened handle is a new track
    ids = associate(stamps, pos, valid, GATE)
    assert len(set(ids[moving])) == 2


def test_the_hand_passing_far_from_a_handle_does_not_carry_it():
    stamps, pos, (gt, gp) = _opening()
    far = (gt, gp + [0.0, 0.0, 0.5])  # the hand never comes within the gate
    ids = associate(stamps, pos, np.ones(len(stamps), bool), GATE, far)
    moving = np.linalg.norm(pos - [2.0, -0.3, 0.8], axis=1) > 1e-9
    assert len(set(ids[moving])) == 2


def test_invalid_rows_get_no_track():
    stamps, pos, carrier = _opening()
    valid = np.arange(len(stamps)) % 3 != 0
    ids = associate(stamps, pos, valid, GATE, carrier)
    assert (ids[~valid] == -1).all() and (ids[valid] >= 0).all()
