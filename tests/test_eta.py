"""Progress texts with the time left."""

import pytest

from legged_tendon.utils.eta import Eta, fmt_duration


def test_eta_from_the_mean_time_per_item():
    t = [100.0]
    eta = Eta(4, clock=lambda: t[0])
    assert eta.text() == "0/4 done, 0 s elapsed" and eta.left_s() is None
    t[0] = 130.0
    assert eta.step() == "1/4 done, 30 s elapsed, ~90 s left"
    t[0] = 700.0  # 600 s for 3 items: 200 s per item, one left
    eta.step(2)
    assert eta.left_s() == pytest.approx(200.0)
    assert eta.step() == "4/4 done, 10 min elapsed"


def test_durations_and_bad_input():
    assert (fmt_duration(45), fmt_duration(720), fmt_duration(9000)) == ("45 s", "12 min", "2.5 h")
    with pytest.raises(ValueError, match="total"):
        Eta(0)
