"""The persistent compilation cache: a second process loads what the first compiled; "off" turns it off."""

import os
import subprocess
import sys

PROBE = """
import sys
import jax, jax.numpy as jp
from hoijax.compile_cache import enable_compilation_cache
events = []
jax.monitoring.register_event_listener(lambda name, **kw: events.append(name))
folder = enable_compilation_cache(sys.argv[1], min_compile_secs=0.0)
print("folder", folder)
f = jax.jit(lambda x: jp.sin(x) @ jp.cos(x).T + 3.0)
print("out", float(f(jp.ones((4, 4)))[0, 0]))
print("hits", events.count("/jax/compilation_cache/cache_hits"))
"""


def _run(arg, tmp_path):
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    env.pop("HOIJAX_JAX_CACHE", None)
    out = subprocess.run([sys.executable, "-c", PROBE, arg], capture_output=True, text=True, env=env,
                         cwd=tmp_path, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    keys = ("folder", "out", "hits")
    return dict(line.split(" ", 1) for line in out.stdout.splitlines() if line.startswith(keys))


def test_cache_is_written_then_reused_by_another_process(tmp_path):
    folder = tmp_path / "jaxcache"
    first = _run(str(folder), tmp_path)
    assert first["folder"] == str(folder.resolve())
    entries = sorted(p.name for p in folder.iterdir() if p.name.endswith("-cache"))
    assert entries, list(folder.iterdir())  # the compiled program was stored
    assert first["hits"] == "0"
    second = _run(str(folder), tmp_path)
    assert second["out"] == first["out"]
    assert int(second["hits"]) >= 1  # loaded, not compiled
    assert sorted(p.name for p in folder.iterdir() if p.name.endswith("-cache")) == entries  # a hit, no new key


def test_off_leaves_the_cache_unset(tmp_path):
    off = _run("off", tmp_path)
    assert off["folder"] == "None" and off["hits"] == "0"
    assert not any(tmp_path.iterdir())
