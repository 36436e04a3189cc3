"""Replay recorded robot data (a ROS 1 / ROS 2 bag or an MCAP file) through the numpy runtime.

    python scripts/run_bag.py --write-demo /tmp/demo_bag                      # a synthetic bag to try it on
    python scripts/run_bag.py --bag /tmp/demo_bag --policies policies --out /tmp/replay

Writes commands.csv, summary.json and replay.png into --out and prints the summary as JSON.  Needs the
``rosbags`` package (``pip install -e ".[ros]"``); no JAX.  The same as ``attend-run``: see
attend_jax/runtime/bag.py for the topics, the clock and the options, docs/ROBOT.md for the robot's side.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from attend_jax.runtime.bag import main  # noqa: E402

if __name__ == "__main__":
    main()
