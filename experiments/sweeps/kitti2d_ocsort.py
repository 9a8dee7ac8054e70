"""OC-SORT's three observation-centric parts (issue 21, item 2) on ``kitti2d``, in the KITTI 2D
protocol: ``mot-jax sweep experiments/sweeps/kitti2d_ocsort.py --workdir
runs/kitti2d_ocsort_sweep --out out/kitti2d_ocsort --workers 2`` (``make kitti2d-ocsort``).

Protocol as ``kitti2d_motion.py``: the 19 KITTI tracking training sequences (train.seqmap +
val.seqmap) on the RRC detections, Car and Pedestrian (class-aware), mot_jax.eval.kitti; each
sequence held out once, the best of the five rows by HOTA over both classes (ties: IDF1) on the
other 18 scored on it ("selected in folds"); d = row - ``kitti2d``, paired bootstrap 95 %
interval over the folds (2,000 resamples, seed 0). The rows, each at OC-SORT's published
settings (nothing tuned here), as ``ocsort_2d.py``: OCR (``experiments/configs/kitti2d_ocr.py``),
OCM (``stages.cascade.cost=iou+0.2*ocm``), ORU around kitti2d's own corner filter
(``motion=oru``, ``oru.base=kalman_xyxy``), and all three. Results: docs/results/kitti2d.md,
"OC-SORT's observation-centric parts".
"""

from mot_jax.sweep import Entry, Sweep

OCR = "experiments/configs/kitti2d_ocr.py"
OCM = "stages.cascade.cost=iou+0.2*ocm"
ORU = ("motion=oru", "oru.base=kalman_xyxy")


def get_sweep() -> Sweep:
  return Sweep(
      name="kitti2d_ocsort",
      kind="kitti2d",
      sequences=("train", "val"),
      folds="loso",
      entries=(Entry("kitti2d", config="kitti2d", family="ocsort"),
               Entry("+OCR", config=OCR, family="ocsort"),
               Entry("+OCM", config="kitti2d", overrides=(OCM,), family="ocsort"),
               Entry("+ORU", config="kitti2d", overrides=ORU, family="ocsort"),
               Entry("+OCR+OCM+ORU", config=OCR, overrides=(OCM, *ORU), family="ocsort")),
      reference="kitti2d",
      metric="HOTA",
      tiebreak=("IDF1",),
      report=("HOTA", "car.HOTA", "pedestrian.HOTA", "car.IDF1", "pedestrian.IDF1",
              "car.MOTA", "pedestrian.MOTA", "car.IDsw", "pedestrian.IDsw"),
      bootstrap=2000,
      seed=0,
  )
