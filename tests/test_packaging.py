"""conf/ is found from an installed wheel too, not only from a checkout."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_wheel_ships_the_configs(tmp_path):
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp_path / "dist"),
                            str(ROOT)], capture_output=True, text=True)
    assert build.returncode == 0, build.stderr[-2000:]
    (wheel,) = (tmp_path / "dist").glob("lfd-*.whl")
    target = tmp_path / "site"
    install = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target),
                              str(wheel)], capture_output=True, text=True)
    assert install.returncode == 0, install.stderr[-2000:]
    # Run from elsewhere, with only the installed copy on the path (not the checkout).
    env = {**os.environ, "PYTHONPATH": str(target)}
    out = subprocess.run([sys.executable, "-c", "import cli.main as m; print(m.conf_dir())"],
                         capture_output=True, text=True, cwd=tmp_path, env=env)
    assert out.stdout.strip() == str(target / "lfd" / "conf")
    out = subprocess.run([sys.executable, "-m", "cli.main", "train", "--cfg", "job", "algo=td3", "env=hopper"],
                         capture_output=True, text=True, cwd=tmp_path, env=env)
    assert out.returncode == 0, out.stderr
    assert "Hopper-v5" in out.stdout and "policy_delay: 2" in out.stdout
