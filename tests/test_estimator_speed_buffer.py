"""The delay buffer's rows (estimator/horizon.py), which the output predictor's kernel reads
instead of the records: always the records' own rows, in the records' order, through
out-of-order pushes, overflow, takes and the moves back to the start of the array."""

import bisect
import itertools
import math
import random

import numpy as np
import pytest

from estimator.horizon import DelayBuffer


@pytest.mark.parametrize("maxlen", [3, 10, 400])
def test_rows_follow_the_records(maxlen):
    rng = np.random.default_rng(maxlen)
    b = DelayBuffer(maxlen)
    t_h, dropped = 0.0, 0
    for k in range(5000):
        t = t_h + rng.uniform(0.0, 0.2)  # often older than the newest: inserted in the middle
        t = round(t, 2)  # shared time stamps, as the sensors' clocks give them
        m = (k, float(rng.integers(0, 3)), rng.normal())  # the record carries its own row
        dropped += b.push(t, m, m[1], m[2])
        if rng.random() < 0.3:
            t_h += 0.01
            due = b.take_due(t_h)
            assert all(r[0] <= t_h for r in due)
        want = np.array([(r[0], r[2][1], r[2][2]) for r in b.items]).reshape(-1, 3)
        assert np.array_equal(b.rows(), want)
        assert len(b) <= maxlen and b.items == sorted(b.items, key=lambda r: (r[0], r[1]))
    assert maxlen == 400 or dropped > 0  # overflow exercised where the buffer is short


def test_records_in_bisect_insort_order_even_with_nan_and_inf_stamps():
    """The order the buffer had before it kept rows: bisect.insort on (t_s, arrival), the
    oldest dropped beyond maxlen; a NaN stamp (which sorts nowhere) included."""
    rnd = random.Random(1)
    for _ in range(100):
        b, ref, seq = DelayBuffer(50), [], itertools.count()
        for k in range(300):
            t = round(rnd.uniform(0.0, 3.0), 2)
            if rnd.random() < 0.05:
                t = rnd.choice([math.nan, math.inf, t])
            b.push(t, k)
            bisect.insort(ref, (t, next(seq), k))
            if len(ref) > 50:
                ref.pop(0)
            assert [r[2] for r in b.items] == [r[2] for r in ref]
            assert np.array_equal(b.rows()[:, 0], np.array([r[0] for r in ref]), equal_nan=True)
