"""tests/test_every_key.py for the 3D configs (a file of its own for the test workers)."""

from __future__ import annotations

import pytest
from test_every_key import ORDER_3D, check_3d, other_weights, scene3d  # noqa: F401


@pytest.mark.slow
@pytest.mark.parametrize("name", ORDER_3D)
def test_every_key_of_a_3d_config_changes_the_output_or_is_refused(name, scene3d, other_weights):
  check_3d(name, scene3d, other_weights)
