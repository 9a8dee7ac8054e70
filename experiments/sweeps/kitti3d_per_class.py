"""The 3D per-class selection (README, "3D tracking on KITTI") as a sweep:
``mot-jax sweep experiments/sweeps/kitti3d_per_class.py --workdir runs/kitti3d_sweep --out
out/kitti3d_per_class --workers 2``.

``kalman3d`` runs one tracker per class (AB3DMOT's way). Each class is a family whose entries
change only that class's ``per_class`` settings around AB3DMOT's (read from its
``AB3DMOT_libs/model.py``: Car GIoU-3D > -0.2, 3 hits; Pedestrian GIoU > -0.4, 1 hit, max_age
4; Cyclist centre distance < 2 m, 3 hits, max_age 4) and the committed ones; the best of each
family by that class's sAMOTA on KITTI ``train.seqmap`` is reported on ``val.seqmap``
(PointRCNN detections, mot_jax.eval.kitti3d: AB3DMOT's evaluation). 3D metrics pool by
evaluating the sequences' result files together (sAMOTA sweeps the score threshold over all
of them), so there is no bootstrap.

Expected (README): chosen Car 3D IoU > 0.01 at 1 hit, Pedestrian GIoU > -0.2 / 2 hits / 2
misses, Cyclist GIoU > -0.6 / 3 hits / 2 misses; on train Car 90.32, Pedestrian 65.03,
Cyclist 64.84 sAMOTA; on val 93.77 / 80.47 / 84.47.
"""

from mot_jax.sweep import Entry, Fold, Sweep


def entry(cls: str, overlap: str, gate: float, n_init: int, misses: int | None = None) -> Entry:
  settings = {"overlap3d": overlap, "gate": gate, "n_init": n_init}
  keys = [f"stages.{st}.{f}={overlap}" for st in ("main", "tentative") for f in ("cost", "gates")]
  keys += [f"{overlap}.gate={gate}", f"tracker.n_init={n_init}"]
  if misses is not None:
    settings |= {"max_age": misses, "output_max_misses": misses}
    keys += [f"tracker.max_age={misses}", f"tracker.output_max_misses={misses}"]
  label = ", ".join(f"{k} {v}" for k, v in settings.items())
  return Entry(name=f"{cls}: {label}", config="kalman3d", family=cls,
               overrides=tuple(f"per_class.{cls}.{k}" for k in keys),
               values=tuple(settings.items()), metric=f"{cls}.sAMOTA")


def get_sweep() -> Sweep:
  car = [entry("car", o, g, n) for o, g in (("iou3d", 0.99), ("giou3d", 1.2)) for n in (1, 3)]
  pedestrian = [entry("pedestrian", "giou3d", g, n, m) for g in (1.2, 1.4) for n in (1, 2)
                for m in (2, 4)]
  cyclist = [entry("cyclist", "giou3d", 1.6, 3, 2), entry("cyclist", "giou3d", 1.6, 1, 2),
             entry("cyclist", "iou3d", 0.99, 3, 1)]
  return Sweep(
      name="kitti3d_per_class",
      kind="kitti3d",
      sequences=("train", "val"),
      folds=(Fold("chosen on train", test=("val",), select=("train",)),),
      entries=tuple(car + pedestrian + cyclist),
      metric="car.sAMOTA",
      report=("car.sAMOTA", "pedestrian.sAMOTA", "cyclist.sAMOTA", "car.MOTA",
              "pedestrian.MOTA", "cyclist.MOTA"),
      pools=(),
      bootstrap=0,
  )
