"""Cheap geometric cues (issue 21, item 3) on the Kalman tracker, on the MOT training sequences
here (5 MOT17 + 8 MOT15): ``mot-jax sweep experiments/sweeps/cues_2d.py --workdir
runs/cues_sweep --out out/cues_2d --workers 2`` (``make cues-2d``).

An ablation against ``kalman``, each cue at its authors' setting (nothing tuned here), in both
of ``kalman``'s stages (the age cascade of confirmed tracks and the tentative tracks' IoU stage):

* HMIoU: Hybrid-SORT's height-modulated IoU in place of eq. 5's IoU, as the cost and the gate
  (``stages.*.cost=hmiou``, ``gates=hmiou``, gate 1 - HMIoU < 0.7 as ``iou.gate``);
* shape: BoostTrack's shape term added to the IoU distance with its weight 0.25
  (``stages.*.cost=iou+0.25*shape``; without BoostTrack's confidence factor);
* both.

Leave one sequence out as ``ocsort_2d.py``: the rows are one family, "selected in folds" is the
entry the other 12 sequences' HOTA picks, scored on the held-out one. d = row - ``kalman``,
paired bootstrap 95 % interval over the sequences (2,000 resamples, seed 0). Results:
docs/results/motchallenge.md, "Cheap cues".
"""

from mot_jax.sweep import Entry, Sweep

STAGES = ("cascade", "iou")
HMIOU = tuple(o for s in STAGES for o in (f"stages.{s}.cost=hmiou",
                                          f"stages.{s}.gates=('hmiou',)"))
SHAPE = tuple(f"stages.{s}.cost=iou+0.25*shape" for s in STAGES)
HMIOU_SHAPE = tuple(o for s in STAGES for o in (f"stages.{s}.cost=hmiou+0.25*shape",
                                                f"stages.{s}.gates=('hmiou',)"))


def get_sweep() -> Sweep:
  return Sweep(
      name="cues_2d",
      kind="mot",
      sequences=("MOT17/train/*", "MOT15/train/*"),
      folds="loso",
      entries=(Entry("kalman", config="kalman", family="cues"),
               Entry("+HMIoU", config="kalman", overrides=HMIOU, family="cues"),
               Entry("+shape", config="kalman", overrides=SHAPE, family="cues"),
               Entry("+HMIoU+shape", config="kalman", overrides=HMIOU_SHAPE, family="cues")),
      reference="kalman",
      metric="HOTA",
      report=("HOTA", "IDF1", "MOTA", "IDsw"),
      bootstrap=2000,
      seed=0,
  )
