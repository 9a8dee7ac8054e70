"""Identity-labelled crops, PK sampling, verification metrics and the Siamese training loop."""

from __future__ import annotations

import dataclasses
import itertools
import json

import cv2
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mot_jax import synthetic
from mot_jax import crops as crop_ops
from mot_jax.appearance import siamese
from mot_jax.data import reid
from mot_jax.training import train_motion, train_siamese

SYNTH = reid.DataConfig(mot17=(), kitti=(), mot15=(), synthetic_seeds=(7, 8), synthetic_frames=30,
                        synthetic_frame_step=2, synthetic_moving_every=0, min_visibility=0.5,
                        source_weights=(("synthetic", 1.0),))
TINY_MODEL = siamese.SiameseConfig(crop_size=16, channels=(4, 6), strides=(2, 2))


@pytest.fixture(scope="module")
def synth_set():
  return reid.build_crop_set(SYNTH, 16)


@pytest.mark.slow
def test_synthetic_crops_have_the_generator_ids(synth_set):
  cs = synth_set
  assert cs.seq_names == ("synthetic/seed7", "synthetic/seed8")
  s0 = SYNTH.stored_size(16)
  assert cs.crops.shape[1:] == (s0, s0, 3) and s0 == 20
  for si, seed in enumerate((7, 8)):
    scene_cfg = synthetic.SceneConfig(seed=seed, num_frames=30)
    scene = synthetic.simulate(scene_cfg)
    keep = ((scene.gt_visibility >= 0.5) & (scene.gt_box[:, 3] >= SYNTH.min_height)
            & ((scene.gt_frame - 1) % 2 == 0))
    mine = cs.seq == si
    assert mine.sum() == keep.sum()
    # Crop k of the sequence is gt row k (frames in order, rows in gt order), with its id.
    gt_ids = np.array([int(cs.id_names[i].split(":")[1]) for i in cs.ids[mine]])
    np.testing.assert_array_equal(gt_ids, scene.gt_id[keep])
    np.testing.assert_array_equal(cs.frame[mine], scene.gt_frame[keep])
    np.testing.assert_allclose(cs.boxes[mine], scene.gt_box[keep])
    # The pixels are the JPEG'd rendered frame cut at the box with the margin.
    frames = list(synthetic.render_frames(scene))
    k = int(np.nonzero(mine)[0][3])
    ok, buf = cv2.imencode(".jpg", frames[cs.frame[k] - 1],
                           [cv2.IMWRITE_JPEG_QUALITY, scene_cfg.jpeg_quality])
    image = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    want = crop_ops.crop_and_resize(image, cs.boxes[k:k + 1], s0, margin=SYNTH.margin)[0]
    np.testing.assert_array_equal(cs.crops[k], want)
  # Identities never repeat across sequences.
  names = [cs.id_names[i] for i in np.unique(cs.ids)]
  assert len(names) == len(set(names)) == cs.num_ids
  assert cs.centre(16).shape == (len(cs), 16, 16, 3)


@pytest.mark.slow
def test_pk_sampler_is_deterministic_and_groups_one_sequence(synth_set):
  s = reid.PKSampler(synth_set, SYNTH.source_weights, num_ids=8, per_id=3, groups=2, seed=5)
  a, b = s.indices(11), s.indices(11)
  np.testing.assert_array_equal(a, b)
  assert not np.array_equal(a, s.indices(12))
  ids = synth_set.ids[a].reshape(8, 3)
  assert np.all(ids == ids[:, :1])  # K consecutive crops per identity
  seqs = synth_set.seq[a].reshape(2, 12)
  assert np.all(seqs == seqs[:, :1])  # each group from one sequence


@pytest.mark.slow
def test_verification_pairs_labels_and_gap(synth_set):
  pairs, labels = reid.verification_pairs(synth_set, 200, 300, seed=0, min_frame_gap=6)
  cs = synth_set
  assert labels.sum() == 200 and (~labels).sum() == 300
  np.testing.assert_array_equal(cs.ids[pairs[:, 0]] == cs.ids[pairs[:, 1]], labels)
  assert np.all(cs.seq[pairs[:, 0]] == cs.seq[pairs[:, 1]])
  assert np.all(np.abs(cs.frame[pairs[labels, 0]] - cs.frame[pairs[labels, 1]]) >= 6)
  assert len({tuple(p) for p in pairs}) == len(pairs)


def test_roc_auc_and_tmr_against_brute_force():
  rng = np.random.default_rng(0)
  scores = np.round(rng.normal(size=300), 1)  # with ties
  labels = rng.random(300) < 0.4
  pos, neg = scores[labels], scores[~labels]
  brute = np.mean([(p > n) + 0.5 * (p == n) for p, n in itertools.product(pos, neg)])
  assert train_siamese.roc_auc(scores, labels) == pytest.approx(brute, abs=1e-12)
  s = np.array([0.9, 0.8, 0.7, 0.6, 0.5] + list(np.linspace(0.0, 0.75, 100)))
  lab = np.array([True] * 5 + [False] * 100)
  tmr, thr = train_siamese.tmr_at_fmr(s, lab, 0.01)
  # One negative of 100 may pass: the threshold is the second-highest negative (0.7424), so
  # only the positives 0.9 and 0.8 are accepted.
  assert thr == pytest.approx(np.linspace(0.0, 0.75, 100)[-2])
  assert tmr == pytest.approx(0.4)


def test_pair_loss_matches_numpy():
  rng = np.random.default_rng(1)
  sim = rng.uniform(-1, 1, (6, 6)).astype(np.float32)
  labels = np.array([0, 0, 1, 1, 2, 2])
  head = train_siamese.init_head(train_siamese.LossConfig(init_scale=4.0, init_threshold=0.25))
  loss, aux = train_siamese.pair_loss(train_siamese.LossConfig(), head, jnp.asarray(sim),
                                      jnp.asarray(labels))
  z = 4.0 * sim - 1.0
  same = (labels[:, None] == labels[None]) & ~np.eye(6, dtype=bool)
  diff = labels[:, None] != labels[None]
  want = 0.5 * (np.log1p(np.exp(-z[same])).mean() + np.log1p(np.exp(z[diff])).mean())
  assert float(loss) == pytest.approx(want, rel=1e-5)
  assert float(aux["threshold"]) == pytest.approx(0.25, rel=1e-5)
  tl, _ = train_siamese.pair_loss(train_siamese.LossConfig(kind="triplet"), head,
                                  jnp.asarray(sim), jnp.asarray(labels))
  hp = np.where(same, sim, np.inf).min(1)
  hn = np.where(diff, sim, -np.inf).max(1)
  assert float(tl) == pytest.approx(np.maximum(0.2 + hn - hp, 0).mean(), rel=1e-5)
  from jax.test_util import check_grads
  check_grads(lambda s, h: train_siamese.pair_loss(train_siamese.LossConfig(), h, s,
                                                   jnp.asarray(labels))[0],
              (jnp.asarray(sim), head), order=1, modes=["rev"])


def test_augment_without_jitter_is_the_centre_crop():
  cfg = train_siamese.AugmentConfig(scale_jitter=0.0, shift_jitter=0.0, flip=False,
                                    brightness=0.0, contrast=0.0, saturation=0.0, p_gray=0.0,
                                    p_occlude=0.0)
  rng = np.random.default_rng(0)
  stored = rng.integers(0, 256, (4, 20, 20, 3), dtype=np.uint8)  # margin 0.125 of 16
  aug = jax.jit(train_siamese.augment, static_argnums=(2, 3, 4, 5))
  out = np.asarray(aug(jax.random.key(0), jnp.asarray(stored), cfg, 16, 0.125, 2))
  np.testing.assert_allclose(out, stored[:, 2:18, 2:18].astype(np.float32), atol=1e-3)
  jittered = np.asarray(aug(jax.random.key(0), jnp.asarray(stored),
                            train_siamese.AugmentConfig(), 16, 0.125, 2))
  assert jittered.shape == (4, 16, 16, 3)
  assert jittered.min() >= 0 and jittered.max() <= 255 and np.all(np.isfinite(jittered))


def _tiny_config(**kw):
  return train_siamese.TrainConfig(
      name="tiny", model=TINY_MODEL, data=SYNTH,
      val_data=dataclasses.replace(SYNTH, synthetic_seeds=(9,)),
      num_ids=4, per_id=2, groups=2, num_steps=2, log_every=1, eval_every=2,
      checkpoint_every=1, val_pairs=50, **kw)


@pytest.mark.slow
def test_training_smoke_run_exports_and_resumes(tmp_path, synth_set):
  cfg = _tiny_config()
  val = reid.build_crop_set(cfg.val_data, 16)
  # Interrupted after one step, then resumed: equal to the uninterrupted run.
  _, s1 = train_siamese.train(cfg, tmp_path / "a", synth_set, val, stop_after=1)
  assert s1["steps"] == 1
  pa, sa = train_siamese.train(cfg, tmp_path / "a", synth_set, val)
  pb, sb = train_siamese.train(cfg, tmp_path / "b", synth_set, val)
  assert sa["steps"] == sb["steps"] == 2
  for x, y in zip(jax.tree.leaves(pa), jax.tree.leaves(pb)):
    np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-6, atol=1e-7)
  rows = train_motion.read_metrics(tmp_path / "a")
  assert [r["step"] for r in rows] == [1, 2]
  assert {"loss", "pos_sim", "neg_sim", "grad_norm", "lr", "val_auc"} <= set(rows[-1])
  assert all(np.isfinite(r["loss"]) for r in rows)
  # Export: calibrated eq. 4 constants from the logistic head, loadable weights.
  model = train_siamese.calibrated_config(cfg, pa["head"])
  w = float(np.exp(pa["head"]["log_scale"]))
  assert model.rate == pytest.approx(w) and model.max_cost == 1.0
  assert siamese.similarity_threshold(model) == pytest.approx(
      -float(pa["head"]["bias"]) / w, rel=1e-5)
  siamese.save_weights(tmp_path / "w", pa["net"], model,
                       train_siamese.provenance(cfg, synth_set, 2))
  params, loaded = siamese.load_weights(tmp_path / "w")
  assert loaded == model
  doc = json.loads((tmp_path / "w.json").read_text())
  assert doc["provenance"]["trained_on"]["mot17"] == []
  # A changed config does not silently resume.
  with pytest.raises(ValueError, match="different config"):
    train_siamese.train(dataclasses.replace(cfg, seed=1), tmp_path / "a", synth_set, val)


def test_real_crops_carry_their_gt_ids(data):
  cfg = reid.DataConfig(mot17=("MOT17-05-FRCNN",), kitti=("0001",), synthetic_seeds=(),
                        mot15=("TUD-Campus",), mot15_frame_step=10)
  cs = reid.build_crop_set(cfg, 32, data)
  assert cs.seq_names == ("mot17/MOT17-05-FRCNN", "mot15/TUD-Campus", "kitti/0001")
  from mot_jax.data import motchallenge
  gt = motchallenge.read_gt(data / "MOT17/train/MOT17-05-FRCNN/gt/gt.txt")
  mine = np.nonzero(cs.seq == 0)[0]
  assert len(mine) > 0 and set(cs.frame[mine]) <= set(range(1, 7))  # only frames with images
  for k in mine[:10]:
    gid = int(cs.id_names[cs.ids[k]].split(":")[1])
    row = (gt.frame == cs.frame[k]) & (gt.ids == gid)
    assert row.sum() == 1
    np.testing.assert_allclose(gt.boxes[row][0], cs.boxes[k])
    assert gt.conf[row][0] == 1 and gt.cls[row][0] == 1 and gt.vis[row][0] >= 0.5
  tud = cs.seq == 1
  assert np.all((cs.frame[tud] - 1) % 10 == 0) and tud.sum() > 0
  assert (cs.seq == 2).sum() > 0
