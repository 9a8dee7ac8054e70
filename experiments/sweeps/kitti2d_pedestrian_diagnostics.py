"""In-sample diagnostics of Pedestrian's own settings in KITTI 2D, from which the grid of
``kitti2d_pedestrian.py`` was chosen (issue 21): ``mot-jax sweep
experiments/sweeps/kitti2d_pedestrian_diagnostics.py --workdir runs/kitti2d_cv_sweep --out
out/kitti2d_pedestrian_diagnostics --workers 2`` (``make kitti2d-pedestrian-diagnostics``).

Each entry is ``kitti2d`` with one Pedestrian setting or a few changed (``per_class.pedestrian.*``:
one tracker per class, the Car tracker ``kitti2d``'s in every entry), scored on all 19 KITTI
tracking training sequences with the RRC detections (mot_jax.eval.kitti); no folds: these rows
are read off the sequences they are scored on, and choose no setting. "one Hungarian" is SORT's
association (one Hungarian step over every track, the tentative stage off); "low-score stage"
is ``experiments/configs/kitti2d_low.py`` (ByteTrack's second pass, declared disabled) switched on
for Pedestrian.
"""

from mot_jax.sweep import Entry, Sweep

P = "per_class.pedestrian."
ONE_HUNGARIAN = ("stages.cascade.tracks=all", "stages.cascade.matcher=hungarian",
                 "stages.iou.enabled=false")
BEST = ("n_init=3", "max_age=10", "det_score_threshold=0.5")
LOW = "experiments/configs/kitti2d_low.py"

# (row label, config, per_class.pedestrian settings: tracker.* unless the key has a part name)
ROWS = (
    ("`kitti2d` (no per_class)", "kitti2d", ()),
    *((s, "kitti2d", tuple(s.split(", "))) for s in (
        "det_score_threshold=0.5", "det_score_threshold=0.6", "n_init=3", "max_age=10",
        "max_age=20", "n_init=3, max_age=10", "n_init=3, max_age=20",
        "n_init=3, max_age=20, det_score_threshold=0.5", "iou.gate=0.5", "iou.gate=0.6",
        "iou.gate=0.8", "motion=kalman", "stages.cascade.matcher=hungarian")),
    ("one Hungarian", "kitti2d", ONE_HUNGARIAN),
    *((f"one Hungarian, {', '.join(s)}", "kitti2d", ONE_HUNGARIAN + s) for s in (
        ("n_init=2", "max_age=10"), ("n_init=3", "max_age=10"), ("n_init=3", "max_age=20"),
        ("n_init=3", "max_age=30"), ("n_init=3", "max_age=10", "iou.gate=0.8"), BEST,
        ("n_init=3", "max_age=10", "det_score_threshold=0.6"),
        ("n_init=3", "max_age=20", "det_score_threshold=0.5"),
        ("n_init=3", "max_age=5", "det_score_threshold=0.5"),
        BEST + ("iou.gate=0.6",), BEST + ("confirm_score=0.9",),
        BEST + ("report_tentative_at_start=true",), BEST + ("output_max_misses=1",),
        BEST + ("output_max_misses=2",))),
    *((f"low-score stage, det_score_threshold={t}, low_score_threshold=0.3", LOW,
       ("stages.low.enabled=true", f"det_score_threshold={t}", "low_score_threshold=0.3"))
      for t in (0.5, 0.6)),
)


def _key(setting: str) -> str:
  part = setting.split("=", 1)[0].split(".")[0]
  return P + (setting if part in ("stages", "iou", "motion") else f"tracker.{setting}")


def get_sweep() -> Sweep:
  return Sweep(
      name="kitti2d_pedestrian_diagnostics",
      kind="kitti2d",
      sequences=("train", "val"),
      folds="none",
      entries=tuple(Entry(label, config=config, overrides=tuple(_key(s) for s in settings),
                          family="diagnostics") for label, config, settings in ROWS),
      report=("pedestrian.HOTA", "pedestrian.IDF1", "pedestrian.MOTA", "car.HOTA"),
      bootstrap=0,
  )
