"""The benchmark scripts' shared helpers (scripts/bench/common.py) that shape what a result file says."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts" / "bench"))
from common import portable  # noqa: E402


def test_a_results_command_names_no_machines_paths():
    command = ("python scripts/bench/dr_robustness.py nominal_from=/work/wt-peers/bench/work/td3_hopper_peers "
               "runs=paper/s0:/work/main/bench/work/x/s0,paper/s1:bench/work/x/s1 replay_from=/home/u/lfd/bench/work/c")
    assert portable(command) == ("python scripts/bench/dr_robustness.py nominal_from=bench/work/td3_hopper_peers "
                                 "runs=paper/s0:bench/work/x/s0,paper/s1:bench/work/x/s1 replay_from=bench/work/c")
    assert portable("python scripts/bench/a.py demos=/data/demos seeds=0,1") == \
        "python scripts/bench/a.py demos=/data/demos seeds=0,1"  # a path outside any checkout's bench/ stays
