"""Cross-validation by sequence of the LSTM tracker against the Kalman tracker (issue 10), as a
sweep: ``make cv-2d`` = ``mot-jax sweep experiments/sweeps/cv_2d.py --workdir runs/cv_2d_sweep
--out out/cv_2d --workers 2``.

Protocol: leave one MOT sequence out. Every MOTChallenge training sequence of the data root
(5 MOT17 + 8 MOT15) is held out once. Its fold's LSTM trains (300 steps of
experiments/configs/lstm_2d.py) on the gt tracklets of the other 12 MOT sequences and of the
KITTI ``train.seqmap`` sequences (a held-out MOT15 ``KITTI-NN`` takes its KITTI twin 00NN out
of training; :func:`mot_jax.sweep.train.fold_config`); the held-out sequence is tracked with the
``lstm`` config on that fold's weights (with the committed model's tracking-time settings: the
Kalman filter coasts from the first missed frame) and with ``kalman``, and scored by
mot_jax.eval.metrics. Pooled rows (all, MOT17, MOT15) give d = LSTM - Kalman with a paired
bootstrap 95 % interval over the folds (2,000 resamples, seed 0).

Expected (docs/results/lstm.md, the committed design's row): d HOTA +0.1
[-0.3, +0.6], d IDF1 +0.1 [-0.5, +0.7], d IDsw +21 [-20, +59], 6 / 13 folds better. Run time:
about 20-25 min on 2 shared cores (13 trainings of 300 steps); a rerun with only tracker
changes reuses the trained models.

"""

from mot_jax.sweep import Entry, Sweep, Train

LSTM_TRAINING = Train(
    trainer="motion2d",
    config="experiments/configs/lstm_2d.py",
    overrides=("num_steps=300",),
    per_fold=True,
    weights_key="lstm.weights",
    # The committed weights' tracking-time settings (experiments/configs/lstm_2d.py's export).
    model_overrides=("coast_mode=kalman", "coast_after=1"),
)


def get_sweep() -> Sweep:
  return Sweep(
      name="cv_2d",
      kind="mot",
      sequences=("MOT17/train/*", "MOT15/train/*"),
      folds="loso",
      entries=(Entry("lstm", config="lstm", train=LSTM_TRAINING),
               Entry("kalman", config="kalman")),
      reference="kalman",
      metric="HOTA",
      report=("HOTA", "IDF1", "IDsw"),
      bootstrap=2000,
      seed=0,
  )
