"""Two-process PPO on localhost through jax.distributed (run by tests/test_ppo.py).

    python tests/multiprocess_ppo.py single            # 1 process, 2 forced devices: the reference
    python tests/multiprocess_ppo.py worker PORT ID    # one of 2 processes, 1 device each
Prints one JSON line: the policy parameter vector's checksum pieces and the last reward.
"""

import json
import os
import sys

mode = sys.argv[1]
n_local = 2 if mode == "single" else 1
os.environ["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={n_local} " + os.environ.get("XLA_FLAGS", "")
os.environ["JAX_PLATFORMS"] = "cpu"

import jax  # noqa: E402

if mode == "worker":
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(coordinator_address=f"127.0.0.1:{sys.argv[2]}", num_processes=2,
                               process_id=int(sys.argv[3]))

sys.path.insert(0, os.path.dirname(__file__))
from multidevice_ppo import run  # noqa: E402

from hoijax.train.ppo import agreed, env_mesh  # noqa: E402

if __name__ == "__main__":
    assert jax.device_count() == 2, jax.devices()
    params, reward, shards, _ = run(env_mesh())
    stop = agreed(jax.process_index() == 0)  # process 0 says stop, process 1 does not: both must stop
    print(json.dumps({"process": jax.process_index(), "params": params[:64].tolist(), "sum": float(params.sum()),
                      "reward": reward, "shards": shards, "stop": stop}))
