"""OC-SORT's three observation-centric parts (issue 21, item 2) on the Kalman tracker, on the
MOT training sequences here (5 MOT17 + 8 MOT15): ``mot-jax sweep experiments/sweeps/ocsort_2d.py
--workdir runs/ocsort_sweep --out out/ocsort_2d --workers 2`` (``make ocsort-2d``).

An ablation, one part at a time and all three, each at OC-SORT's published settings (nothing
tuned here), against ``kalman``:

* OCR: ``experiments/configs/kalman_ocr.py``, a last stage matching the tracks left unmatched to
  the high-score detections left by the IoU of the track's last observed box (IoU > 0.3);
* OCM: ``stages.cascade.cost=iou+0.2*ocm`` (``vdc_weight`` 0.2, ``delta_t`` 3);
* ORU: ``motion=oru`` around Deep SORT's filter (``oru.base=kalman``, the reference's filter).

Leave one sequence out as ``motion_2d.py``: the five rows are one family, so "selected in
folds" is the entry that the other 12 sequences' HOTA picks, scored on the held-out one; the
part rows are fixed designs (their pooled scores choose nothing). d = row - ``kalman`` with a
paired bootstrap 95 % interval over the sequences (2,000 resamples, seed 0). Results:
docs/results/motchallenge.md, "OC-SORT's observation-centric parts".
"""

from mot_jax.sweep import Entry, Sweep

OCR = "experiments/configs/kalman_ocr.py"
OCM = "stages.cascade.cost=iou+0.2*ocm"
ORU = "motion=oru"


def get_sweep() -> Sweep:
  return Sweep(
      name="ocsort_2d",
      kind="mot",
      sequences=("MOT17/train/*", "MOT15/train/*"),
      folds="loso",
      entries=(Entry("kalman", config="kalman", family="ocsort"),
               Entry("+OCR", config=OCR, family="ocsort"),
               Entry("+OCM", config="kalman", overrides=(OCM,), family="ocsort"),
               Entry("+ORU", config="kalman", overrides=(ORU,), family="ocsort"),
               Entry("+OCR+OCM+ORU", config=OCR, overrides=(OCM, ORU), family="ocsort")),
      reference="kalman",
      metric="HOTA",
      report=("HOTA", "IDF1", "MOTA", "IDsw"),
      bootstrap=2000,
      seed=0,
  )
