"""Training the LSTM motion model: smoke step, resume, NaN guard, data parallel, overrides."""

import dataclasses
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mot_jax import config_utils
from mot_jax.data import tracklets
from mot_jax.motion import lstm
from mot_jax.training import train_motion as tm

ROOT = Path(__file__).resolve().parents[1]


def synthetic_windows(n_tracks=24, length=30, window_len=5, seed=0) -> tracklets.Windows:
  """Constant-velocity tracklets with a little noise, cut into windows."""
  rng = np.random.default_rng(seed)
  tracks = []
  for i in range(n_tracks):
    start = np.concatenate([rng.uniform(100, 500, 2), rng.uniform(20, 60, 1),
                            rng.uniform(60, 150, 1)])
    vel = np.concatenate([rng.normal(0, 3, 2), rng.normal(0, 0.2, 2)])
    n = length if i % 4 else 3  # some tracklets shorter than a window
    boxes = start + np.arange(n)[:, None] * vel + rng.normal(0, 0.3, (n, 4))
    tracks.append(tracklets.Tracklet(boxes, (640.0, 480.0), "syn", f"s:{i}:0"))
  return tracklets.make_windows({"syn": tracks}, window_len, 2)


def tiny_config(**kw) -> tm.TrainConfig:
  cfg = tm.TrainConfig(
      model=lstm.LSTMConfig(hidden_size=8, head_hidden=4, anchors=(-1.0, 0.0, 1.0),
                            target_scale=100.0),
      data=tracklets.DataConfig(source_weights=(("syn", 1.0),), window_len=5),
      optim=tm.OptimConfig(learning_rate=1e-2, warmup_steps=0),
      batch_size=8, num_steps=6, log_every=2, eval_every=2, checkpoint_every=2, eval_windows=8)
  return dataclasses.replace(cfg, **kw)


@pytest.fixture(scope="module")
def windows():
  return synthetic_windows()


def test_windows_and_augmentation(windows):
  assert windows.boxes.shape[1:] == (6, 4) and windows.valid.shape[1] == 6
  assert not windows.valid.all() and windows.valid[:, :2].all()
  cfg = tracklets.DataConfig(p_clean=0.0, p_drop=0.3, p_gap=1.0, max_gap=3)
  boxes = jnp.asarray(windows.boxes[:16])
  augment = jax.jit(tracklets.augment, static_argnums=2)
  obs, conf, missed = augment(jax.random.key(0), boxes, cfg)
  assert obs.shape == boxes.shape and conf.shape == missed.shape == boxes.shape[:2]
  assert not np.any(missed[:, 0]) and np.any(missed)
  assert np.all((conf >= cfg.conf_min) & (conf <= 1)) and np.all(obs[..., 2:] >= 1)
  clean = augment(jax.random.key(0), boxes, dataclasses.replace(cfg, p_clean=1.0))
  np.testing.assert_array_equal(clean[0], boxes)
  np.testing.assert_array_equal(clean[1], 1.0)


def test_sampler_is_deterministic_per_step(windows):
  s = tracklets.WindowSampler(windows, (("syn", 1.0),), seed=3)
  np.testing.assert_array_equal(s.indices(5, 32), s.indices(5, 32))
  assert not np.array_equal(s.indices(5, 32), s.indices(6, 32))
  with pytest.raises(ValueError, match="no sampling weight"):
    tracklets.WindowSampler(windows, (("kitti", 1.0),), seed=0)


@pytest.mark.slow
def test_one_training_step(tmp_path, windows):
  cfg = tiny_config(num_steps=1, log_every=1)
  before = lstm.init_params(cfg.model, jax.random.key(cfg.seed))
  params, summary = tm.train(cfg, cfg.model, tmp_path, windows, windows)
  assert summary["steps"] == 1
  rows = tm.read_metrics(tmp_path)
  assert [r["step"] for r in rows] == [1]
  for key in ("loss", "ce", "reg", "grad_norm", "param_norm", "lr", "val_loss"):
    assert np.isfinite(rows[0][key]), key
  saved = config_utils.from_dict(tm.TrainConfig, json.loads((tmp_path / "config.json").read_text()))
  assert saved == cfg
  changed = [not np.allclose(a, b) for a, b in zip(jax.tree.leaves(params),
                                                    jax.tree.leaves(before))]
  assert any(changed)


@pytest.mark.slow
def test_checkpoint_resume_continues_and_matches(tmp_path, windows):
  cfg = tiny_config()
  straight, _ = tm.train(cfg, cfg.model, tmp_path / "a", windows)
  _, first = tm.train(cfg, cfg.model, tmp_path / "b", windows, stop_after=4)
  assert first["steps"] == 4
  assert sorted(int(p.name) for p in (tmp_path / "b" / "checkpoints").iterdir()
                if p.name.isdigit()) == [2, 4]
  resumed, second = tm.train(cfg, cfg.model, tmp_path / "b", windows)
  assert second["steps"] == 6
  assert [r["step"] for r in tm.read_metrics(tmp_path / "b")] == [2, 4, 6]
  for a, b in zip(jax.tree.leaves(resumed), jax.tree.leaves(straight)):
    np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-7)
  # A run with a different model in the same workdir is refused.
  other = dataclasses.replace(cfg, loss=lstm.LossConfig(lambda_c=2.0), num_steps=8)
  with pytest.raises(ValueError, match="different config"):
    tm.train(other, other.model, tmp_path / "b", windows)


@pytest.mark.slow
def test_ctrl_c_checkpoints_the_steps_done_and_the_rerun_resumes(tmp_path, windows, monkeypatch):
  """SIGINT while a step runs: that step finishes, is logged and checkpointed (though
  checkpoint_every is far away), KeyboardInterrupt follows; the rerun resumes from it and
  ends where an uninterrupted run ends."""
  import os
  import signal
  cfg = tiny_config(checkpoint_every=500)
  straight, _ = tm.train(cfg, cfg.model, tmp_path / "a", windows)
  batch = tracklets.WindowSampler.batch

  def interrupting(self, step, size):
    if step == 2:
      os.kill(os.getpid(), signal.SIGINT)
    return batch(self, step, size)

  monkeypatch.setattr(tracklets.WindowSampler, "batch", interrupting)
  with pytest.raises(KeyboardInterrupt):
    tm.train(cfg, cfg.model, tmp_path / "b", windows)
  monkeypatch.setattr(tracklets.WindowSampler, "batch", batch)
  assert sorted(int(p.name) for p in (tmp_path / "b" / "checkpoints").iterdir()
                if p.name.isdigit()) == [3]
  resumed, summary = tm.train(cfg, cfg.model, tmp_path / "b", windows)
  assert summary["steps"] == 6
  assert [r["step"] for r in tm.read_metrics(tmp_path / "b")] == [2, 3, 4, 6]
  for a, b in zip(jax.tree.leaves(resumed), jax.tree.leaves(straight)):
    np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-7)


def test_orbax_round_trip_into_abstract_state(tmp_path):
  cfg = tiny_config()
  trainer = tm.Trainer(cfg, cfg.model)
  state = jax.device_put(trainer.init_state(jax.random.key(1)), trainer.replicated)
  mngr = tm.checkpoint_manager(tmp_path, cfg)
  mngr.save(0, args=tm.ocp.args.StandardSave(state))
  mngr.wait_until_finished()
  restored = tm.restore_or_init(mngr, trainer, jax.random.key(2))
  mngr.close()
  assert jax.tree.structure(restored) == jax.tree.structure(state)
  for a, b in zip(jax.tree.leaves(restored), jax.tree.leaves(state)):
    np.testing.assert_array_equal(a, b)


@pytest.mark.slow
def test_non_finite_loss_raises_naming_the_step(tmp_path, windows):
  bad = dataclasses.replace(windows, boxes=np.full_like(windows.boxes, np.nan))
  cfg = tiny_config()
  with pytest.raises(FloatingPointError, match="step 0"):
    tm.train(cfg, cfg.model, tmp_path, bad)


def test_metric_writer_rejects_nan(tmp_path):
  w = tm.MetricWriter(tmp_path, tiny_config(), 0)
  with pytest.raises(FloatingPointError, match="step 7.*'loss'"):
    w.write(7, {"loss": float("nan")})


def test_overrides():
  cfg = tiny_config()
  new = config_utils.apply_overrides(cfg, ["loss.lambda_c=0.5", "model.anchors=[-0.1,0,0.1]",
                                           "loss.reg_mask=true", "batch_size=16"])
  assert new.loss.lambda_c == 0.5 and new.model.anchors == (-0.1, 0.0, 0.1)
  assert new.loss.reg_mask == "true" and new.batch_size == 16
  with pytest.raises(config_utils.ConfigError, match=r"unknown config key 'loss.lambda_x'; did "
                     r"you mean 'loss.lambda_r' or 'loss.lambda_c'\? the keys of 'loss': "
                     r"loss.lambda_c, loss.lambda_r, loss.huber_delta, loss.reg_mask$"):
    config_utils.apply_overrides(cfg, ["loss.lambda_x=1"])
  with pytest.raises(config_utils.ConfigError, match="expected an int"):
    config_utils.apply_overrides(cfg, ["batch_size=1.5"])
  with pytest.raises(config_utils.ConfigError, match="config group"):
    config_utils.apply_overrides(cfg, ["loss=1"])
  with pytest.raises(config_utils.ConfigError, match="reg_mask"):
    config_utils.apply_overrides(cfg, ["loss.reg_mask=both"])
  with pytest.raises(config_utils.ConfigError, match="key=value"):
    config_utils.apply_overrides(cfg, ["loss.lambda_c"])
  back = config_utils.from_dict(tm.TrainConfig, json.loads(json.dumps(config_utils.to_dict(new))))
  assert back == new


def test_shipped_configs_load():
  path = ROOT / "experiments" / "configs" / "lstm_2d.py"
  default = config_utils.load_config_file(str(path))
  paper = config_utils.load_config_file(f"{path}:paper")
  assert isinstance(default, tm.TrainConfig) and default.model.anchor_mode != "fixed"
  assert paper.model.anchors == (0.0, 0.1, 0.5, 0.8) and paper.model.target_scale == 1.0
  assert paper.loss.reg_mask == "pred"


@pytest.mark.slow
def test_data_parallel_on_two_devices(tmp_path):
  """In a subprocess with 2 host devices: the batch is sharded, the loss equals 1 device's."""
  script = textwrap.dedent(f"""
      import sys, jax, numpy as np
      sys.path.insert(0, {str(ROOT / "tests")!r})
      from test_train_motion import synthetic_windows, tiny_config
      from mot_jax.training import train_motion as tm
      assert jax.device_count() == 2, jax.devices()
      cfg = tiny_config()
      w = synthetic_windows()
      losses = []
      for devices in (jax.devices(), jax.devices()[:1]):
        t = tm.Trainer(cfg, cfg.model, devices=devices)
        state = jax.device_put(t.init_state(jax.random.key(0)), t.replicated)
        batch = t.put_batch(tm.tracklets.WindowSampler(w, cfg.data.source_weights, 0)
                            .batch(0, cfg.batch_size))
        if len(devices) == 2:
          assert len(batch["boxes"].sharding.device_set) == 2
          assert batch["boxes"].addressable_shards[0].data.shape[0] == cfg.batch_size // 2
        state, m = t.train_step(state, batch)
        state, m = t.train_step(state, batch)
        assert len(state.params["lstm"]["hi"]["kernel"].sharding.device_set) == len(devices)
        losses.append(float(m["loss"]))
      np.testing.assert_allclose(losses[0], losses[1], rtol=1e-5)
      params, summary = tm.train(cfg, cfg.model, {str(tmp_path)!r}, w, w)
      assert summary["steps"] == cfg.num_steps
      print("OK", losses)
      """)
  env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2",
             JAX_PLATFORMS="cpu")
  res = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True,
                       timeout=300)
  assert res.returncode == 0, res.stderr[-3000:]
  assert "OK" in res.stdout


def test_real_splits_are_disjoint_by_sequence(data):
  cfg = tracklets.DataConfig()
  seqs = {}
  for split in ("train", "val"):
    tr = tracklets.load_tracklets(data, cfg, split)
    assert set(tr) == {"mot17", "mot15", "kitti"}
    seqs[split] = {t.name.split(":")[0] for ts in tr.values() for t in ts}
    for ts in tr.values():
      for t in ts[:50]:
        assert len(t.boxes) >= cfg.min_len and np.all(t.boxes[:, 2:] > 0)
  assert not seqs["train"] & seqs["val"]
  assert {"MOT17-10-FRCNN", "MOT17-13-FRCNN", "KITTI-13", "0013"} <= seqs["val"]
  assert "KITTI-17" in seqs["train"] and "0017" in seqs["train"]


@pytest.mark.slow
def test_train_2d_command_runs_and_resumes(tmp_path, data):
  sys.path.insert(0, str(ROOT / "experiments"))
  import train_2d
  argv = ["--workdir", str(tmp_path / "run"), "--data-root", str(data),
          "--set", "num_steps=2", "--set", "batch_size=8", "--set", "log_every=1",
          "--set", "eval_every=1", "--set", "checkpoint_every=1", "--set", "eval_windows=8",
          "--set", "model.hidden_size=8", "--set", "model.head_hidden=4",
          "--export", str(tmp_path / "export" / "w")]
  import hashlib
  committed = sorted((ROOT / "mot_jax" / "weights").iterdir())
  digest = lambda: [hashlib.sha256(p.read_bytes()).hexdigest() for p in committed]  # noqa: E731
  before = digest()
  train_2d.main(argv + ["--stop-after", "1"])
  assert [r["step"] for r in tm.read_metrics(tmp_path / "run")] == [1]
  assert not (tmp_path / "export" / "w.msgpack").exists()
  train_2d.main(argv)
  assert [r["step"] for r in tm.read_metrics(tmp_path / "run")] == [1, 2]
  ev = json.loads((tmp_path / "run" / "eval.json").read_text())
  assert {"kitti", "mot17"} <= set(ev) and ev["kitti"]["lstm"]["n"] > 1000
  params, cfg = lstm.load_weights(tmp_path / "export" / "w")
  assert cfg.hidden_size == 8 and len(cfg.anchor_table) == cfg.num_anchors
  assert digest() == before  # the package's weights are untouched


@pytest.mark.slow
def test_export_set_writes_tracking_keys_into_the_exported_json_only(tmp_path):
  """train_2d --export-set: the exported JSON carries the overrides, the weights are the run's."""
  sys.path.insert(0, str(ROOT / "experiments"))
  import train_2d
  cfg = lstm.LSTMConfig(hidden_size=8, head_hidden=4)
  params = lstm.init_params(cfg, jax.random.key(0))
  lstm.save_weights(tmp_path / "run" / "lstm_2d", params, cfg)
  train_2d.export_weights(tmp_path / "run" / "lstm_2d", tmp_path / "export" / "w",
                          ["coast_mode=kalman", "coast_after=2"])
  got, got_cfg = lstm.load_weights(tmp_path / "export" / "w")
  assert got_cfg == dataclasses.replace(cfg, coast_mode="kalman", coast_after=2)
  assert all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(params)))
  assert lstm.load_weights(tmp_path / "run" / "lstm_2d")[1] == cfg  # the run's own file stays


def _recipe(makefile: str, target: str) -> str:
  """The command lines of a Makefile target."""
  lines = makefile.split(f"\n{target}:", 1)[1].split("\n")[1:]
  out = []
  for line in lines:
    if not line.startswith("\t"):
      break
    out.append(line.strip())
  return " ".join(out)


def test_training_targets_never_replace_the_package_weights():
  """make train-* write runs/ only (whatever ARGS say, short of an explicit --export); the
  export-* targets are the ones that replace mot_jax/weights/*, with the committed settings."""
  makefile = (ROOT / "Makefile").read_text()
  for name, script in (("2d", "train_2d"), ("bev", "train_bev"), ("siamese", "train_siamese")):
    train = _recipe(makefile, f"train-{name}")
    assert f"experiments/{script}.py" in train and "--export" not in train, train
    assert "--workdir" not in train, train  # the workdir follows the --set overrides
    export = _recipe(makefile, f"export-{name}")
    assert f"experiments/{script}.py" in export and "--export mot_jax/weights/" in export, export
  assert "--export-set coast_mode=kalman --export-set coast_after=1" in _recipe(makefile,
                                                                                "export-2d")


def test_the_default_workdir_follows_the_overrides():
  assert config_utils.workdir_for("runs/lstm_2d", []) == "runs/lstm_2d"
  assert (config_utils.workdir_for("runs/lstm_2d", ["loss.lambda_c=0.5"])
          == "runs/lstm_2d_loss.lambda_c-0.5")
  long = config_utils.workdir_for("runs/x", [f"model.hidden_size={i}" for i in range(20)])
  assert len(long) < 70 and long != config_utils.workdir_for("runs/x", ["model.hidden_size=1"])
