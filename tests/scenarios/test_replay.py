"""Replays of a run folder: the ticks an animation at a frame rate shows."""

import numpy as np

from scenarios.render.replay import frame_ticks


def test_frame_ticks_show_the_last_tick_at_or_before_each_frame_time():
    t = np.arange(-50, 1234) * 1e-3
    for fps, speed in ((10, 1.0), (7, 2.0), (25, 0.5)):
        ticks = frame_ticks(t, fps, speed)
        assert ticks[-1] == len(t) - 1
        for k, tick in enumerate(ticks[:-1]):
            time = t[0] + k * speed / fps
            expected = max(i for i in range(len(t)) if t[i] <= time + 1e-9)
            assert tick == expected
