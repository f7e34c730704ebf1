"""Write `examples/door_demonstration.csv`: one simulated demonstration of the 30 cm door.

The Table I identification run of the door (scene ``revolute_r30``: the arm attached to the
handle through the compliant grasp, configuration IDENT, the careful emulated operator opening
the door by about 24 degrees; plant mismatch ``services.simulator.mismatch.DEFAULT``), in one
process on simulated time, deterministic from the seeds. Every 10th state (100 Hz) of the whole
run goes into the CSV in the format `screwrail identify` reads: ``t,x,y,z,qx,qy,qz,qw`` (TCP
pose, base frame) and ``fx,fy,fz,mx,my,mz`` (the wrench the environment exerts on the tool, at
the F/T sensor origin, sensor frame; the sensor origin is 0.13 m behind the TCP).

    .venv/bin/python examples/door_demonstration.py [--out examples/door_demonstration.csv]
    .venv/bin/screwrail identify examples/door_demonstration.csv \
        --sensor-origin 0 0 -0.13 --grasp-stiffness 30000 300 --json
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from experiments.artifacts import CSV_COLUMNS, trajectory_table
from experiments.lockstep import run
from experiments.settings import Settings
from experiments.table1 import jobs

SCENE = "revolute_r30"
SCALE = 0.5  # half the Table I task's travel and duration
DECIMATION = 10  # 1 kHz -> 100 Hz


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).with_suffix(".csv"))
    args = parser.parse_args()
    settings = Settings(scale=SCALE, table1_scenes=(SCENE,), rrd=False, csv=False)
    (job,) = jobs(settings, None)
    table = trajectory_table(run(job.spec))[::DECIMATION]
    np.savetxt(args.out, table, delimiter=",", header=",".join(CSV_COLUMNS), comments="",
               fmt="%.9g")
    print(f"{args.out}: {len(table)} rows")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
