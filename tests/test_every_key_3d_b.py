"""The other half of tests/test_every_key_3d.py (a file of its own for the test workers)."""

from __future__ import annotations

import pytest
from test_every_key import check_3d, other_weights, scene3d  # noqa: F401
from test_every_key_3d import ELSEWHERE


@pytest.mark.slow
@pytest.mark.parametrize("name, shard", ELSEWHERE)
def test_every_key_of_a_3d_config_changes_the_output_or_is_refused(name, shard, scene3d,
                                                                   other_weights):
  check_3d(name, scene3d, other_weights, (shard, 2 if name == "kalman3d" else 1))
