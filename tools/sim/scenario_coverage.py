"""Print which pose methods have their marks in view along a bench scenario's truth trajectory.

    PYTHONPATH=. /work/venv/bin/python tools/sim/scenario_coverage.py [SCENARIO ...] [--every 0.1]

SCENARIO is a scenario name (bench, soft-holder, tumble, ...) or a rig file; default all.
The arm is driven by a truth-fed reach (jamicbot.sim.coverage.ReachOracle), not the drop loop.
"""

from __future__ import annotations

import argparse
import sys

from jamicbot.errors import UsageError
from jamicbot.rig import load_rig
from jamicbot.sim.coverage import format_coverage, run_coverage
from jamicbot.sim.scenarios import SCENARIOS, scenario_path


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenarios", nargs="*", default=list(SCENARIOS))
    p.add_argument("--every", type=float, default=0.1, help="table row interval, s")
    args = p.parse_args()
    try:
        for name in args.scenarios:
            rig = load_rig(scenario_path(name))
            print(format_coverage(name, run_coverage(rig), args.every))
            print()
    except UsageError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
