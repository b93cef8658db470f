"""Shared fixtures: real data from ../shared/data (when present) and MJX functions compiled once."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"
if "HOIJAX_DATA" not in os.environ and SHARED.exists():
    os.environ["HOIJAX_DATA"] = str(SHARED)
os.environ.setdefault("JAX_PLATFORMS", "cpu")
# XLA:CPU's multi-threaded Eigen pool deadlocks on vmapped MJX steps on the 2-core machine
# (seen with jax 0.10.2): run CPU kernels single-threaded.
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")

# MJX env steps take minutes to compile on XLA:CPU; a warm persistent cache (data/cache/jax/, shared by the
# xdist workers) loads them in seconds.  HOIJAX_JAX_CACHE=off measures the cold suite.
from hoijax.compile_cache import enable_compilation_cache  # noqa: E402

enable_compilation_cache()


@pytest.fixture(scope="session")
def data_root() -> Path:
    root = Path(os.environ.get("HOIJAX_DATA", SHARED))
    if not (root / "reference").exists():
        pytest.skip(f"real data not found under {root} (set HOIJAX_DATA)")
    return root


@pytest.fixture(scope="session")
def reference(data_root):
    from hoijax.assets.reference import read_reference

    return read_reference()


@pytest.fixture(scope="session")
def table_env():
    """Humanoid + largetable env (default scene config) with reset/step jitted once per test run."""
    import jax

    from hoijax.envs.core import EnvConfig, HumanoidEnv

    env = HumanoidEnv(EnvConfig(object_name="largetable"))
    return env, jax.jit(env.reset), jax.jit(env.step)
