"""The multi-host training path, run as two local processes under ``jax.distributed``.

Each process is one "host" (``jax.distributed.initialize`` on localhost, CPU collectives over
gloo) with its own CPU devices; each feeds its share of the global batch through
``Trainer.put_batch`` (``jax.make_array_from_process_local_data``), and the gradient all-reduce
crosses the process boundary. The test checks that this run takes the same steps as one
process with one device on the same global batches: same loss per step and same parameters
after N steps, to 1e-5.

The worker is this file run as a script (``python tests/test_multihost.py worker ...``), so the
test needs no helper module.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
NUM_STEPS = 4


def _free_port() -> int:
  with socket.socket() as s:
    s.bind(("127.0.0.1", 0))
    return s.getsockname()[1]


def _run_steps(devices=None) -> dict:
  """NUM_STEPS training steps of the tiny config on ``devices`` (default: all global ones).

  Returns:
    the losses per step, the parameters after the last step (from this process's first shard
    of the replicated state), the number of global and local devices, and how many rows of
    each global batch this process holds.
  """
  import jax
  sys.path.insert(0, str(ROOT / "tests"))
  from test_train_motion import synthetic_windows, tiny_config
  from mot_jax.data import tracklets
  from mot_jax.training import train_motion as tm

  cfg = tiny_config(num_steps=NUM_STEPS)
  windows = synthetic_windows()
  trainer = tm.Trainer(cfg, cfg.model, devices)
  sampler = tracklets.WindowSampler(windows, cfg.data.source_weights, cfg.seed)
  state = jax.device_put(trainer.init_state(jax.random.key(cfg.seed)), trainer.replicated)
  losses, local_rows = [], []
  for step in range(NUM_STEPS):
    batch = trainer.put_batch(sampler.batch(step, cfg.batch_size))
    assert batch["boxes"].shape[0] == cfg.batch_size, batch["boxes"].shape
    local_rows.append(sum(s.data.shape[0] for s in batch["boxes"].addressable_shards))
    state, metrics = trainer.train_step(state, batch)
    losses.append(float(metrics["loss"].addressable_shards[0].data))
  params = jax.tree.map(lambda a: np.asarray(a.addressable_shards[0].data).tolist(),
                        state.params)
  return {"losses": losses, "params": params, "mesh_size": trainer.mesh.devices.size,
          "local_device_count": jax.local_device_count(), "process_count": jax.process_count(),
          "local_rows": local_rows, "step": int(state.step.addressable_shards[0].data)}


def _worker(process_id: int, num_processes: int, port: int, out_path: str) -> None:
  import jax
  jax.config.update("jax_cpu_collectives_implementation", "gloo")
  if num_processes > 1:
    jax.distributed.initialize(coordinator_address=f"127.0.0.1:{port}",
                               num_processes=num_processes, process_id=process_id,
                               initialization_timeout=60)
  Path(out_path).write_text(json.dumps(_run_steps()))
  if num_processes > 1:
    jax.distributed.shutdown()


def _launch(n: int, local_devices: int, tmp: Path) -> list[subprocess.Popen]:
  port = _free_port()
  env = dict(os.environ, JAX_PLATFORMS="cpu",
             XLA_FLAGS=f"--xla_force_host_platform_device_count={local_devices}",
             PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
  return [subprocess.Popen([sys.executable, __file__, "worker", str(i), str(n), str(port),
                            str(tmp / f"out{i}.json")], env=env, stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, text=True) for i in range(n)]


def _kill(procs: list[subprocess.Popen]) -> None:
  for p in procs:
    if p.poll() is None:
      p.kill()
      p.communicate()


def _wait(procs: list[subprocess.Popen], timeout: float = 240) -> None:
  try:
    for p in procs:
      out, _ = p.communicate(timeout=timeout)
      assert p.returncode == 0, f"worker failed (rc {p.returncode}):\n{out[-4000:]}"
  finally:
    _kill(procs)


@pytest.mark.slow
def test_two_processes_take_the_same_steps_as_one(tmp_path):
  # Two "hosts" of two CPU devices each: a 4-device mesh spanning both processes.
  procs = _launch(2, 2, tmp_path)
  try:
    # The reference, while they run: this process, one device, the same global batches.
    import jax
    ref = json.loads(json.dumps(_run_steps(jax.local_devices()[:1])))
  except BaseException:
    _kill(procs)
    raise
  _wait(procs)
  assert ref["mesh_size"] == 1
  batch = 8  # tiny_config().batch_size
  assert ref["local_rows"] == [batch] * NUM_STEPS
  for i in range(2):
    got = json.loads((tmp_path / f"out{i}.json").read_text())
    assert got["process_count"] == 2 and got["mesh_size"] == 4
    assert got["local_device_count"] == 2
    # Each process holds only its half of every global batch.
    assert got["local_rows"] == [batch // 2] * NUM_STEPS
    assert got["step"] == NUM_STEPS
    np.testing.assert_allclose(got["losses"], ref["losses"], rtol=1e-5, atol=1e-6)
    flat_got = _leaves(got["params"])
    flat_ref = _leaves(ref["params"])
    assert flat_got.keys() == flat_ref.keys()
    for k in flat_ref:
      np.testing.assert_allclose(flat_got[k], flat_ref[k], rtol=1e-5, atol=1e-5, err_msg=k)
  # The steps did change the parameters (the comparison is not between two initial states).
  assert ref["losses"][0] != ref["losses"][-1]


def _leaves(tree, prefix="") -> dict[str, np.ndarray]:
  if isinstance(tree, dict):
    out = {}
    for k, v in tree.items():
      out.update(_leaves(v, f"{prefix}{k}/"))
    return out
  return {prefix: np.asarray(tree)}


if __name__ == "__main__":
  if len(sys.argv) == 6 and sys.argv[1] == "worker":
    _worker(int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5])
  else:
    sys.exit("usage: test_multihost.py worker PROCESS_ID NUM_PROCESSES PORT OUT_JSON")
