"""One sample's readings assembled from their messages: complete, re-sent, or with a message missing."""

import numpy as np
from railmpc_core.loop.sensor_frame import SensorFrames

SLOTS = ((0,), (1,), (2, 3))  # two accelerometers, then a message with two deflections


def test_a_frame_is_handed_on_when_all_its_messages_came():
    frames = SensorFrames(SLOTS)
    assert frames.add(5, 1, np.array([0.2])) == []
    assert frames.add(5, 2, np.array([0.3, 0.4])) == []
    [(stamp, s)] = frames.add(5, 0, np.array([0.1]))
    assert stamp == 5 and s.tolist() == [0.1, 0.2, 0.3, 0.4]


def test_a_rejected_message_leaves_nan_in_its_slots():
    frames = SensorFrames(SLOTS)
    frames.add(5, 0, np.array([0.1]))
    frames.add(5, 1, None)
    [(_, s)] = frames.add(5, 2, np.array([0.3, 0.4]))
    assert np.isnan(s[1]) and s[[0, 2, 3]].tolist() == [0.1, 0.3, 0.4]


def test_a_newer_stamp_closes_an_incomplete_frame_as_a_dropout():
    frames = SensorFrames(SLOTS)
    frames.add(5, 0, np.array([0.1]))
    done = frames.add(6, 0, np.array([0.5]))
    assert [stamp for stamp, _ in done] == [5] and np.isnan(done[0][1][1:]).all()
    assert frames.dropouts == 1


def test_a_re_sent_frame_is_handed_on_once_more_for_the_cached_command_and_older_ones_never():
    frames = SensorFrames(SLOTS)
    for message, values in enumerate((np.array([0.1]), np.array([0.2]), np.array([0.3, 0.4]))):
        frames.add(5, message, values)
    [(stamp, s)] = frames.add(5, 0, np.array([0.1]))  # the lock-step sim re-sending step 5
    assert stamp == 5 and np.isnan(s).all()  # the control loop answers a repeated stamp from its cache
    assert frames.add(5, 1, np.array([0.2])) == [] and frames.add(4, 0, np.array([0.0])) == []
