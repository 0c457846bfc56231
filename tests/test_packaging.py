"""The installed wheel carries its MJCF assets."""

import os
import subprocess
import sys

import pytest


@pytest.mark.slow
def test_wheel_finds_assets(tmp_path):
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                    "-w", str(tmp_path / "dist"), root], check=True)
    wheels = list((tmp_path / "dist").glob("mjnav-*.whl"))
    assert len(wheels) == 1
    site = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site),
                    str(wheels[0])], check=True)
    code = ("import mjnav, mjnav.resources as r; p = r.mjcf_path('diffdrive.xml'); "
            "q = r.mjcf_path('arena.xml'); print(mjnav.__file__); print(p); print(q)")
    env = {**os.environ, "PYTHONPATH": str(site), "MUJOCO_GL": "egl"}
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True,
                         env=env, cwd=tmp_path).stdout.split()
    assert all(line.startswith(str(site)) for line in out), out
    env_code = "import mjnav; e = mjnav.make_env('low', seed=0); print(e.reset().observation['state'].shape)"
    out = subprocess.run([sys.executable, "-c", env_code], check=True, capture_output=True, text=True,
                         env=env, cwd=tmp_path).stdout
    assert "(12,)" in out
