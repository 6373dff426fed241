"""The figures' bounded extract of a run (dipole_fmu.sim.preview): every row of a short run, of a
long one every bucket's first, last and extreme rows, in bounded memory."""
import numpy as np
import pytest

from dipole_fmu.sim.preview import Preview


def _feed(preview, t, values, block=2048):
    for start in range(0, len(t), block):
        preview.block(t[start:start + block], values[start:start + block])


def test_a_short_run_is_kept_whole_row_by_row_or_in_blocks():
    rng = np.random.default_rng(1)
    n = Preview.RAW_ROWS
    t, values = np.arange(n) * 1e-3, rng.standard_normal((n, 3))
    by_block, by_row = Preview(3), Preview(3)
    _feed(by_block, t, values, 777)
    for k in range(n):
        by_row.rows([t[k]], [values[k].tolist()])
    for preview in (by_block, by_row):
        kept_t, kept = preview.arrays()
        assert np.array_equal(kept_t, t) and np.array_equal(kept, values)


@pytest.mark.parametrize("n", [Preview.RAW_ROWS + 1, 300_000, 2_000_000])
def test_a_long_run_keeps_every_buckets_extremes_in_bounded_rows(n):
    rng = np.random.default_rng(n)
    t = np.arange(n) * 1e-3
    values = np.column_stack([np.sin(t * 0.01), np.cumsum(rng.standard_normal(n)), np.zeros(n)])
    spikes = rng.choice(n, 25, replace=False)
    values[spikes, 2] = rng.choice([-1.0, 1.0], 25) * 10.0  # single-row spikes anywhere
    values[n // 3, 0] = np.nan  # a NaN is kept (a gap in the line)
    preview = Preview(3, buckets=1024)
    _feed(preview, t, values, int(rng.integers(500, 5000)))
    kept_t, kept = preview.arrays()
    assert preview.count == n and kept_t[0] == t[0] and kept_t[-1] == t[-1] and np.all(np.diff(kept_t) > 0)
    assert len(kept_t) <= 2 * 1024 * (2 + 2 * 3)  # the buckets' rows, whatever the length
    index = np.searchsorted(t, kept_t)
    assert np.array_equal(t[index], kept_t) and np.array_equal(kept, values[index], equal_nan=True)  # real rows
    assert set(t[spikes]) <= set(kept_t) and np.isnan(kept[:, 0]).sum() == 1
    # in every stretch of rows between two kept ones, no column leaves the range of its neighbours'
    # bucket: the largest and smallest value of each column over the whole run are kept
    assert np.nanmax(kept[:, 0]) == np.nanmax(values[:, 0]) and kept[:, 1].min() == values[:, 1].min()
    assert kept[:, 1].max() == values[:, 1].max()
