"""The gains of docs/gains.md, found by `ddmr tune` (docs/tune.md).

Tunes the PID of the paper's robot (controller sampled at 1 kHz) and of a 3 kg robot with
24 V motors (examples/tuning/robot_3kg.toml) over the same robustness set
(examples/tuning/robust.toml: 256 draws of payload, chassis mass, motor resistance, wheel
radius, pose noise and delay), 100 trials each, into runs/tuning-paper and runs/tuning-3kg.
Each prints its tuned gains and the held-out p95 error of the starting and the tuned gains;
report.html in each directory shows the study. About two minutes each on a 2-core machine.

    python examples/gain_scan.py
"""

import sys
from pathlib import Path

from ddmr.cli import main

HERE = Path(__file__).resolve().parent
PAPER = HERE.parent / "src" / "ddmr" / "scenarios" / "paper_payload_pid.toml"
ROBUST = HERE / "tuning" / "robust.toml"
STUDIES = {
    "runs/tuning-paper": [str(PAPER), "--set", "simulation.mode=sampled"],
    "runs/tuning-3kg": [str(HERE / "tuning" / "robot_3kg.toml")],
}

if __name__ == "__main__":
    for out, scenario in STUDIES.items():
        print(f"== {out}")
        status = main(["tune", *scenario, "--loop", "pid", "--robust", str(ROBUST), "--trials", "100", "--out", out])
        if status:
            sys.exit(status)
