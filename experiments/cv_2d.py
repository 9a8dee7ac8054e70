"""Cross-validation by sequence of the LSTM tracker against the Kalman tracker (issue 10).

    python experiments/cv_2d.py --steps 300 --workdir runs/cv_2d_sweep --out out/cv_2d

The grid is the sweep definition experiments/sweeps/cv_2d.py, run by ``mot-jax sweep`` (``make
cv-2d`` runs it directly); this script is that sweep with the lever flags below applied to it
(``--steps``, ``--train-set``, ``--lstm-set``, ``--kalman-set``, ``--lstm-model-set``,
``--folds``) and writes the sweep's tables (OUT/sweep.md, sweep.json, sweep.png).

Protocol: **leave one MOT sequence out**. Every MOTChallenge training sequence in the data root
(here 5 MOT17 + 8 MOT15) is held out once. Its fold's LSTM trains (``--steps`` steps of the
config in experiments/configs/lstm_2d.py) on the gt tracklets of the other 12 MOT sequences
and of the KITTI ``train.seqmap`` sequences; then the held-out sequence is tracked with the
``lstm`` tracker on that fold's weights and with the ``kalman`` tracker
(:func:`mot_jax.runner.track_many`) and scored (:func:`mot_jax.eval.metrics.evaluate_folders`).
A MOT15 ``KITTI-NN`` sequence is KITTI tracking sequence 00NN: when it is held out, its KITTI
twin leaves the training set too. The KITTI sequences are training data only: this script
tracks MOTChallenge sequences (KITTI tracking is scored by another protocol), so leaving a
KITTI sequence out would shrink the training set without adding a test point.

Why leave-one-out rather than k-fold: there are only 13 test units, and the interval is a
bootstrap over folds; 13 paired differences give a far better interval than 5, and each fold's
model sees 12/13 of the MOT data, the closest to the final model trained on everything.
``--folds K`` switches to K folds by sequence (a seeded shuffle dealt round-robin) when
training is too slow for 13 folds.

Reported: per fold (held-out sequence) HOTA / IDF1 / IDsw of both trackers and their
difference (LSTM - Kalman), the LSTM's and Kalman's next-frame IoU on that sequence's gt
tracklets, and pooled rows (all sequences, MOT17, MOT15): the difference of the pooled metrics
(counts summed over the sequences, as TrackEval combines them) with a paired bootstrap 95 %
interval: folds are resampled with replacement (seeded), the same resample for both trackers,
and the pooled difference recomputed; the interval is the 2.5 / 97.5 percentiles.

Resumable: every trained model and every tracking cell is cached under ``--workdir`` by the
hash of everything it depends on (the sweep's cache: the training config with its sequences,
the resolved tracker config with the weights' files, the code version and the input files),
never by a fold index, so a rerun skips what is done and a change of settings trains or
tracks anew only what it affects.

Design choices of the LSTM tracker are compared on these pooled numbers: ``--train-set``
overrides the training config (``--train-set model.point_estimate=argmax``), ``--lstm-set`` the
LSTM tracker (``--lstm-set output=detection``), ``--kalman-set`` the Kalman one,
``--lstm-model-set`` the fold models' own config at tracking time (``--lstm-model-set
coast_mode=velocity``: a tracking-time key of ``LSTMConfig``; the trained weights are reused,
copied with the changed config under ``workdir/variants``).

Run time (the pre-sweep script), measured with ``--steps 300`` on 2 CPU cores shared with other jobs: 21.6 min wall
(11 min CPU) for the 13 folds, ~65-130 s per fold (training at ~4 steps/s under that load);
a rerun with only tracker overrides (trained models cached) took 2.0 min. That run printed,
pooled over the 13 sequences: HOTA 43.2 (LSTM) vs 44.5 (Kalman), d -1.3 [-2.2, +0.2]; IDF1
51.6 vs 53.0, d -1.5 [-2.9, +0.1]; IDsw 783 vs 699, d +84 [+32, +141]. 300 steps is a tenth
of the default schedule: on 2 of the 5 MOT17 folds (MOT17-02, -04) that model predicts the
next frame of the held-out gt tracklets worse than Kalman (avg IoU 92.0 / 92.7 vs 95.7 / 96.6).

Levers measured with this protocol (issue 10; ``--steps 300``, the same 13 folds; pooled d =
LSTM - Kalman with its 95 % interval; Kalman 44.5 HOTA / 53.0 IDF1 / 699 IDsw):

* baseline: d HOTA -1.3 [-2.2, +0.2], d IDF1 -1.5 [-2.9, +0.1], d IDsw +84.
* ``--train-set data.max_gap=30``: -2.0 [-3.0, -0.2], -1.8 [-3.3, -0.3], +88.
* ``--lstm-model-set coast_mode=velocity --lstm-model-set coast_after=1`` (baseline models):
  -1.5 [-2.4, +0.1], -1.7 [-3.3, -0.0], +76; on the max_gap=30 models -2.0, -1.7, +74.
* ``--lstm-set tracker.matching=deepsort``: -1.4 [-2.3, +0.0], -1.6 [-3.0, -0.0], +109.
* ``--train-set model.delta_norm=box``: -1.1 [-1.8, -0.4], -2.0 [-3.6, -0.4], +99; with the
  velocity fallback (coast_after=1): -0.4 [-1.8, +0.3], -1.0 [-3.4, +0.0], +53 (MOT17 alone:
  +0.1 HOTA, -0.1 IDF1, +2 IDsw); coast_after=3: -0.6, -1.3, +89; coast_after=5: -0.7,
  -1.5, +96.
* ``--train-set model.delta_norm=box --train-set data.jitter_floor=0.05 --train-set
  data.p_clean=0.0``: -1.5 [-2.4, -1.1], -1.8 [-3.0, -0.7], +80 (PETS09-S2L1 -9.2 IDF1 and
  TUD-Campus -5.6 instead of -11.8 / -9.6 without the floor; MOT17 worse).

* the same committed design (box + velocity 1) at ``--steps 1000``: -0.5 [-1.2, +0.3],
  -0.9 [-2.5, +0.5], +95 (2-sigma coverage median 0.815): a longer schedule does not help.

A Kalman filter beside the LSTM (issue 10, this round; box-normalised models):

* ``--lstm-model-set coast_mode=kalman --lstm-model-set coast_after=1`` (coast on the filter
  from the second missed frame; 300-step box models): -0.2 [-1.4, +0.3], -0.4 [-2.1, +0.3],
  +34; PETS09-S2L1 still -10.8 IDF1.
* plus ``--lstm-model-set observe=filtered`` at tracking time only (the LSTM fed the filter's
  posterior; the models trained on raw boxes): -0.5 [-1.3, -0.2], -0.1 [-0.6, +0.4], -3;
  PETS09-S2L1 +0.2 IDF1 (from -10.8), MOT17 -0.7 HOTA.
* trained that way (``--train-set model.observe=filtered``), coast_mode kalman 1: -0.1
  [-0.6, +0.3], -0.1 [-0.7, +0.5], +11; with ``--lstm-set output=posterior``: +0.0
  [-0.3, +0.5], -0.0 [-0.6, +0.5], +20; with ``tracker.matching=deepsort`` as well (the
  committed design): +0.1 [-0.3, +0.6], +0.1 [-0.5, +0.7], +21 (6 / 13 folds better).
* the committed design at ``--steps 1000``: -0.0 [-0.5, +0.4], -0.1 [-0.9, +0.4], +33.

No variant beats Kalman on pooled HOTA and IDF1 beyond the noise: the best ties it.

Training already coasts through gaps as tracking does (``lstm.rollout`` scans the tracker's
``update``: a missed frame feeds the model its own prediction with the missed flag, and the
loss at every step, inside a gap too, is against the true box), so the gaps are not a
train / track mismatch beyond their length (training: uniform 1..8 inside 20-step windows;
detector misses here: 41 % one frame, 19 % longer than 8, 95th percentile 35).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Sequence
from pathlib import Path

from mot_jax import errors
from mot_jax.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
DEFINITION = ROOT / "experiments" / "sweeps" / "cv_2d.py"


def cv_sweep(*, steps: int = 300, train_overrides: Sequence[str] = (),
             lstm_overrides: Sequence[str] = (), kalman_overrides: Sequence[str] = (),
             lstm_model_overrides: Sequence[str] = (), num_folds: int = 0,
             config: str | None = None):
  """experiments/sweeps/cv_2d.py with the levers applied: the training config's steps and
  overrides, the LSTM and Kalman trackers' overrides, the fold models' tracking-time keys
  (added to the definition's own), K folds by sequence instead of leave-one-out."""
  if steps < 1:
    raise InputError(f"--steps must be >= 1, got {steps}")
  from mot_jax.sweep import load_sweep
  sweep = load_sweep(DEFINITION)
  lstm, kalman = sweep.entries
  base = lstm.train
  train = dataclasses.replace(
      base, config=config or base.config,
      overrides=tuple(o for o in base.overrides if not o.startswith("num_steps="))
      + (f"num_steps={steps}",) + tuple(train_overrides),
      model_overrides=base.model_overrides + tuple(lstm_model_overrides))
  lstm = dataclasses.replace(lstm, overrides=lstm.overrides + tuple(lstm_overrides), train=train)
  kalman = dataclasses.replace(kalman, overrides=kalman.overrides + tuple(kalman_overrides))
  return dataclasses.replace(sweep, entries=(lstm, kalman),
                             folds=num_folds if num_folds else sweep.folds)


def main(argv=None) -> int:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--steps", type=int, default=300, help="training steps per fold")
  parser.add_argument("--workdir", default="runs/cv_2d_sweep", help="cache folder (resumable)")
  parser.add_argument("--data-root", default=None, help="default: $MOT_JAX_DATA or ../shared/data")
  parser.add_argument("--out", default="out/cv_2d", help="folder of sweep.md / .json / .png")
  parser.add_argument("--config", default=None, help="training config.py[:variant]")
  parser.add_argument("--train-set", action="append", default=[], metavar="KEY=VALUE",
                      help="training config override (repeatable)")
  parser.add_argument("--lstm-set", action="append", default=[], metavar="KEY=VALUE",
                      help="LSTM tracker config override, e.g. output=detection")
  parser.add_argument("--kalman-set", action="append", default=[], metavar="KEY=VALUE",
                      help="Kalman tracker config override")
  parser.add_argument("--lstm-model-set", action="append", default=[], metavar="KEY=VALUE",
                      help="fold models' LSTMConfig override at tracking time, e.g. "
                           "coast_mode=velocity")
  parser.add_argument("--folds", type=int, default=0,
                      help="0: leave one sequence out (default); K: K folds by sequence")
  parser.add_argument("--workers", type=int, default=2, help="local worker processes")
  parser.add_argument("--ray", default=None, metavar="auto|ADDRESS", help="a Ray cluster")
  parser.add_argument("--debug", action="store_true", help="print tracebacks on errors")
  args = parser.parse_args(argv)

  def go():
    from mot_jax.cpu_affinity import setup_process
    from mot_jax.sweep import run
    setup_process()
    sweep = cv_sweep(steps=args.steps, train_overrides=args.train_set,
                     lstm_overrides=args.lstm_set, kalman_overrides=args.kalman_set,
                     lstm_model_overrides=args.lstm_model_set, num_folds=args.folds,
                     config=args.config)
    summary = run.run_sweep(sweep, args.workdir, args.out, data_root=args.data_root,
                            workers=args.workers, ray=args.ray)
    from mot_jax.sweep import tables
    print(tables.markdown(summary))

  return errors.run_reported(Path(__file__).name, go, debug=args.debug)


if __name__ == "__main__":
  sys.exit(main())
