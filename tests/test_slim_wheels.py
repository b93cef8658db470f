"""experiments/slim_wheels.py on a synthetic wheel: the dropped members go, RECORD names exactly what stays."""

import importlib.util
import zipfile
from pathlib import Path

SCRIPT = Path(__file__).parents[1] / "experiments" / "slim_wheels.py"
spec = importlib.util.spec_from_file_location("slim_wheels", SCRIPT)
slim_wheels = importlib.util.module_from_spec(spec)
spec.loader.exec_module(slim_wheels)


def test_slim_drops_viewers_and_keeps_record_consistent(tmp_path):
    wheel = tmp_path / "mujoco-3.17.0-cp312-cp312-manylinux_2_28_x86_64.whl"
    members = {"mujoco/__init__.py": b"x" * 10, "mujoco/libmujoco.so.3.17.0": b"y" * 1000,
               "mujoco/experimental/studio/window.so": b"z" * 5000, "mujoco/_simulate.so": b"s" * 3000,
               "mujoco/include/mujoco/mujoco.h": b"h" * 100}
    record = "\n".join(f"{n},sha256=abc,{len(b)}" for n, b in members.items())
    record += "\nmujoco-3.17.0.dist-info/RECORD,,\n"
    with zipfile.ZipFile(wheel, "w") as z:
        for n, b in members.items():
            z.writestr(n, b)
        z.writestr("mujoco-3.17.0.dist-info/RECORD", record)
    before, after = slim_wheels.slim(wheel)
    assert after < before
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        rec = z.read("mujoco-3.17.0.dist-info/RECORD").decode().split()
    assert names == {"mujoco/__init__.py", "mujoco/libmujoco.so.3.17.0", "mujoco-3.17.0.dist-info/RECORD"}
    assert {line.split(",")[0] for line in rec} == names
    assert slim_wheels.slim(tmp_path / "brax-0.14.2-py3-none-any.whl") is None  # other wheels are left alone
