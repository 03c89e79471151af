"""hrcr._borrow: borrowed views and matrix views are the same memory as their owners."""

from __future__ import annotations

import numpy as np
from numba import njit

from hrcr._borrow import borrowed, matrix_view


@njit(cache=False)
def _use(buf, pair):
    b = borrowed(buf)
    p = borrowed(pair)
    v = matrix_view(buf, 2, 3, 4)
    b[0] = 7.0  # writes through to buf
    p[0][1] = -1.0  # and to the tuple's array
    return v.copy(), p[0].sum(), p[1], b.shape[0]


def test_borrowed_views_share_memory_and_values():
    buf = np.arange(20.0)
    first = np.ones(3)
    v, s, x, size = _use(buf, (first, 2.5))
    assert np.array_equal(v, np.arange(20.0)[2:14].reshape(3, 4))
    assert buf[0] == 7.0 and first[1] == -1.0
    assert s == 1.0 and x == 2.5 and size == 20
