"""Discharge the same silo with disks and with pills, from Python.

    python examples/silo_comparison.py [OUT_DIR]     (SPHEROPOLY_SMOKE=1: tiny and short)
"""

import copy
import os
import sys
from pathlib import Path

from spheropoly.studies.scene_run import DEFAULT_SILO, run_silo

smoke = os.environ.get("SPHEROPOLY_SMOKE") == "1"
out = Path(sys.argv[1] if len(sys.argv) > 1 else "silo-example")
for shape in ["disk", "pill"]:
    scene = copy.deepcopy(DEFAULT_SILO)
    scene["grains"]["shape"] = shape
    if smoke:
        scene["silo"].update(width=12.0, height=24.0, outlet=5.0)
        scene["grains"]["count"] = 60
        scene["run"]["duration"] = 1.0
    result = run_silo(scene, out / shape, progress=not smoke, overwrite=True)
    s = result["summary"]
    print(f"{shape}: {s['exits']} exits, Q = {s['flow_rate']['rate']:.3g} grains/time, "
          f"packing {s['packing_fraction']:.3f}, ended by {s['ended_by']}")
