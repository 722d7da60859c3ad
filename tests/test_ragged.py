"""`numerics.ragged.pad_ragged`: rows of different lengths in one array, each row's values where `align` puts them
and `fill` elsewhere."""

from __future__ import annotations

import numpy as np
import pytest

from wormti.numerics.ragged import pad_ragged


def test_rows_and_blocks_stack_in_order_padded_after_their_values():
    a, b = np.array([1.0, 2.0, 3.0]), np.array([[4.0], [5.0]])
    out = pad_ragged([a, b, np.array([6.0, 7.0])])
    np.testing.assert_array_equal(out, [[1, 2, 3], [4, np.nan, np.nan], [5, np.nan, np.nan], [6, 7, np.nan]])
    assert out.dtype == np.float64


def test_end_alignment_puts_the_values_in_the_last_columns():
    """As a batch's node field holds strings of fewer nodes: inert (zero) nodes first, the string at the bottom."""
    out = pad_ragged([np.array([1, 2]), np.array([3, 4, 5, 6])], width=5, fill=0.0, align="end")
    np.testing.assert_array_equal(out, [[0, 0, 0, 1, 2], [0, 3, 4, 5, 6]])


def test_dtype_widens_only_for_a_fill_the_rows_cannot_hold():
    state = [np.array([1, 2], dtype=np.int8), np.array([0], dtype=np.int8)]
    assert pad_ragged(state, fill=-1).dtype == np.int8
    nan = pad_ragged(state)
    assert nan.dtype == np.float64 and np.isnan(nan[1, 1]) and nan[0, 1] == 2
    assert pad_ragged([np.array([1, 2], dtype=np.int8)] * 2).dtype == np.int8  # nothing padded: kept
    assert pad_ragged(state, fill=-1, dtype=np.float32).dtype == np.float32


def test_width_refuses_rows_it_cannot_hold():
    with pytest.raises(ValueError, match="does not fit"):
        pad_ragged([np.zeros(4)], width=3)
    with pytest.raises(ValueError, match="align"):
        pad_ragged([np.zeros(4)], align="middle")
    assert pad_ragged([]).shape == (0, 0)
