"""tests/test_every_key.py for the 3D configs (files of their own for the test workers:
kalman3d's keys, the most, are split between this file and test_every_key_3d_b.py)."""

from __future__ import annotations

import pytest
from test_every_key import ORDER_3D, check_3d, other_weights, scene3d  # noqa: F401

# (config, shard) pairs of this file; test_every_key_3d_b.py holds the others.
HERE = [("kalman3d", 0), ("bev_lstm", 0)]
ELSEWHERE = [("kalman3d", 1), ("ab3dmot", 0)]


def test_the_shards_cover_every_3d_config():
  assert sorted({n for n, _ in HERE + ELSEWHERE}) == sorted(ORDER_3D)


@pytest.mark.slow
@pytest.mark.parametrize("name, shard", HERE)
def test_every_key_of_a_3d_config_changes_the_output_or_is_refused(name, shard, scene3d,
                                                                   other_weights):
  check_3d(name, scene3d, other_weights, (shard, 2 if name == "kalman3d" else 1))
