"""The 3D tracker's per-class choices by cross-validation over sequences (issue 22, item 4):
``mot-jax sweep experiments/sweeps/kitti3d_cv.py --data-root ../shared/data --workdir
runs/kitti3d_cv_sweep --out out/kitti3d_cv --workers 2`` (``make kitti3d-cv``).

All 19 KITTI tracking sequences here (the train and val seqmaps together, PointRCNN
detections, AB3DMOT's evaluation), 5 folds by sequence. Each class is a family whose entries
change only that class's settings of ``kalman3d`` as it was before (``kalman3d_pre_cv.py``:
the per-class settings chosen on train.seqmap; the rows say "kalman3d") by one
of this issue's parts: the score a coasting track reports (``tracker.coast_score_decay``),
score-aware confirmation (``tracker.confirm_score``, where the class needs hits) and the
second pass for low-score detections (``experiments/configs/kalman3d_two_stage.py``, with its
score split; it changes every class, and a family reads only its own class's metrics); and
AB3DMOT's own rules for the class (config ``ab3dmot``), alone, with the coasting score decay and
(where it needs hits) score-aware confirmation. In
each fold each family's best entry by that class's sAMOTA on the other four
folds is scored on the held-out one; the "selected in folds" rows pool those. Reference:
``ab3dmot`` (AB3DMOT's own settings), so d is ours minus AB3DMOT's, per class. 3D metrics pool
by evaluating the result files together, so d and its interval are of the mean per-fold
difference weighted by the class's gt count (mot_jax.sweep.tables). ``kalman3d`` now ships
the majority choices (Car and Cyclist the second pass, Pedestrian AB3DMOT's rules with the
coasting decay 0.8).
"""

from mot_jax.sweep import Entry, Sweep

CLASSES = ("car", "pedestrian", "cyclist")
PRE_CV = "experiments/configs/kalman3d_pre_cv.py"  # kalman3d before this sweep's choices
TWO_STAGE = "experiments/configs/kalman3d_two_stage.py"
# What each class's variants change (class-level keys, per_class.<class>. prepended).
VARIANTS = {
    "coast decay 0.5": (PRE_CV, ("tracker.coast_score_decay=0.5",)),
    "coast decay 0.8": (PRE_CV, ("tracker.coast_score_decay=0.8",)),
    "coast decay 1": (PRE_CV, ("tracker.coast_score_decay=1.0",)),
    "confirm >= 0.9": (PRE_CV, ("tracker.confirm_score=0.9",)),
    "two-stage 0.5": (TWO_STAGE, ()),
    "two-stage 0.5, coast decay 0.5": (TWO_STAGE, ("tracker.coast_score_decay=0.5",)),
}
# AB3DMOT's own per-class rules (config ``ab3dmot``) in every class's family, alone and with the
# parts above that apply to them: the protocol keeps AB3DMOT's setting unless another is
# chosen, and an entry can only be chosen if it is in the family.
AB3DMOT_VARIANTS = {
    "ab3dmot": ("ab3dmot", ()),
    "ab3dmot, coast decay 0.5": ("ab3dmot", ("tracker.coast_score_decay=0.5",)),
    "ab3dmot, coast decay 0.8": ("ab3dmot", ("tracker.coast_score_decay=0.8",)),
    "ab3dmot, confirm >= 0.9": ("ab3dmot", ("tracker.confirm_score=0.9",)),
}
NEEDS_HITS = ("pedestrian", "cyclist")  # kalman3d confirms Car tracks at birth (n_init 1)
AB3DMOT_NEEDS_HITS = ("car", "cyclist")  # AB3DMOT's min_hits 3 (Pedestrian: 1)


def entries_of(cls: str) -> list[Entry]:
  out = [Entry(name=f"{cls}: kalman3d", config=PRE_CV, family=cls,
               metric=f"{cls}.sAMOTA")]
  for label, (config, keys) in (VARIANTS | AB3DMOT_VARIANTS).items():
    hits = AB3DMOT_NEEDS_HITS if config == "ab3dmot" else NEEDS_HITS
    if "confirm" in label and cls not in hits:
      continue
    over = tuple(f"per_class.{cls}.{k}" for k in keys)
    out.append(Entry(name=f"{cls}: {label}", config=config, family=cls, overrides=over,
                     metric=f"{cls}.sAMOTA"))
  return out


def get_sweep() -> Sweep:
  entries = [Entry(name="ab3dmot", config="ab3dmot", family="ab3dmot")]
  for cls in CLASSES:
    entries += entries_of(cls)
  return Sweep(
      name="kitti3d_cv",
      kind="kitti3d",
      sequences=("train", "val"),
      folds=5,
      entries=tuple(entries),
      metric="car.sAMOTA",
      report=tuple(f"{c}.{m}" for m in ("sAMOTA", "MOTA") for c in CLASSES),
      reference="ab3dmot",
      bootstrap=2000,
  )
