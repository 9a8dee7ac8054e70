"""tests/test_every_key.py for the MobileNetV2 configs (a file of its own for the test workers)."""

from __future__ import annotations

import pytest
from test_every_key import MOBILENET_2D, check_2d, other_weights, scene2d  # noqa: F401

pytestmark = pytest.mark.optimized  # MobileNetV2's convolutions run long: optimised code is faster


@pytest.mark.slow
@pytest.mark.parametrize("name", MOBILENET_2D)
def test_every_key_of_a_mobilenet_config_changes_the_output_or_is_refused(name, scene2d,
                                                                          other_weights):
  check_2d(name, scene2d, other_weights)
