"""Tracking-quality regression: the Kalman tracker's per-sequence scores on the real data.

A change that moves tracking quality (association, lifecycle, motion model, data layer) shows
up here. The pinned values come from ``mot-jax track <seqs> --out OUT`` + ``mot-jax eval`` with
the default ``kalman`` config (Deep SORT's matching rule); update them only together with the
README's tables, saying why in the commit. Tolerances: the scores are deterministic on a given
machine; 0.05 points and 2 IDsw allow for float rounding across CPUs, not for real changes.
"""

from __future__ import annotations

import pytest

from mot_jax import runner
from mot_jax.eval import metrics

pytestmark = pytest.mark.optimized  # the pinned scores are those of users' runs, compiled as theirs

# sequence: (MOTA, IDF1, HOTA, IDsw)
PINNED = {
    "MOT17-02-FRCNN": (31.855, 39.261, 33.032, 48),
    "MOT17-04-FRCNN": (53.521, 60.781, 51.889, 45),
    "MOT17-05-FRCNN": (46.147, 55.377, 42.974, 31),
    "MOT17-10-FRCNN": (50.962, 44.842, 39.549, 181),
    "MOT17-13-FRCNN": (48.170, 55.724, 45.411, 125),
    "ADL-Rundle-6": (37.672, 45.516, 35.063, 57),
    "ETH-Bahnhof": (40.185, 57.445, 43.346, 58),
    "ETH-Sunnyday": (57.158, 75.323, 55.751, 11),
    "KITTI-13": (5.512, 37.470, 26.042, 21),
    "KITTI-17": (57.687, 73.290, 47.743, 7),
    "PETS09-S2L1": (62.399, 48.587, 37.862, 75),
    "TUD-Campus": (53.203, 66.352, 47.590, 4),
    "Venice-2": (17.715, 39.223, 31.768, 36),
}


@pytest.fixture(scope="module")
def kalman_scores(data, tmp_path_factory):
  seqs = sorted((data / "MOT17" / "train").glob("MOT17-*")) + sorted(
      (data / "MOT15" / "train").iterdir())
  out = tmp_path_factory.mktemp("kalman")
  runner.track_many(seqs, out, "kalman", progress=False)
  per_seq, _ = metrics.evaluate_folders(seqs, out)
  return per_seq


@pytest.mark.slow
@pytest.mark.parametrize("seq", sorted(PINNED))
def test_kalman_tracker_scores_pinned(seq, kalman_scores):
  mota, idf1, hota, idsw = PINNED[seq]
  got = kalman_scores[seq]
  assert got["MOTA"] == pytest.approx(mota, abs=0.05)
  assert got["IDF1"] == pytest.approx(idf1, abs=0.05)
  assert got["HOTA"] == pytest.approx(hota, abs=0.05)
  assert abs(got["IDsw"] - idsw) <= 2
