"""pd's warm start (issue 23 item 8): taking over a running plant, its running mean of the head
starts where it would be had pd run all along (from the rows ACTIVATE hands over), not at the
head's position at the swap. The truth is the same first-order filter run over the whole passive
run from its first step (what a pd "shadow" would hold)."""
import numpy as np

from tests.controller_client.ctl_helpers import plant, run_with_history, welcome_for
from controller_client.controllers import make_controller


def _filtered(zs, a):
    ref = zs[0]
    for z in zs:
        ref += a * (z - ref)
    return ref


def test_the_running_mean_starts_where_it_would_be():
    p = plant("frame")
    passive = make_controller("passive")
    passive.reset(welcome_for(p))
    y, hist, _ = run_with_history(p, passive, 6000)  # 6 s at 250 km/h: past the start's transient
    pd = make_controller("pd")
    pd.reset(welcome_for(p))
    i = [n for n, _ in p.measurements].index("z_head")
    zs = np.array([r[1 + i] for r in hist])
    truth = _filtered(zs, pd.smoothing)
    k = len(hist) + 1
    pd.warm_start(k, hist[-2000:])  # the default: the last 2 s
    swing = np.ptp(zs[-1000:])  # how far the head moves over a span
    assert abs(pd.reference - truth) < 0.05 * swing, (pd.reference, truth, swing)
    cold = make_controller("pd")
    cold.reset(welcome_for(p))
    cold.warm_start(k, hist[-10:])  # 10 rows: the mean is the head's position, off by its swing
    assert abs(cold.reference - truth) > 5 * abs(pd.reference - truth)


def test_no_history_starts_as_at_step_zero():
    p = plant("frame")
    pd = make_controller("pd")
    pd.reset(welcome_for(p))
    pd.warm_start(0, [])
    y = p.reset()
    assert np.isfinite(pd(0, y)).all() and pd.reference == y[[n for n, _ in p.measurements].index("z_head")]
