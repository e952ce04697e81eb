"""A car-like (1,1) base asked to move its gripper at 2 m/s; alpha_s and slow-down."""

import sys

from wbc.scenarios.script import main

SPEED = 2.0  # [m/s] nominal gripper speed (the rear wheels top out at 1.2 m/s)
ADAPTATION = True  # slow the line down while alpha_s < 0.3
EE_GAIN = 5.0  # [1/s] gripper task gain
POSTURE_GAIN = 4.0  # [1/s] posture potential gain

if __name__ == "__main__":
    sys.exit(
        main(
            "too_fast",
            speed=SPEED,
            adaptation=ADAPTATION,
            ee_gain=EE_GAIN,
            posture_gain=POSTURE_GAIN,
        )
    )
