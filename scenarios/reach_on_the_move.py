"""TIAGo (2,0) reaches four targets beyond its arm's reach while driving."""

import sys

from wbc.scenarios.script import main

SPEED = 0.3  # [m/s] mean gripper speed along each line
EE_GAIN = 4.0  # [1/s] gripper task gain
JOINT_LIMIT_GAIN = 2.0  # [1/s] joint-limit potential gain
TOLERANCE = 0.02  # [m] position error that ends a reach

if __name__ == "__main__":
    sys.exit(
        main(
            "reach_on_the_move",
            speed=SPEED,
            ee_gain=EE_GAIN,
            joint_limit_gain=JOINT_LIMIT_GAIN,
            tolerance=TOLERANCE,
        )
    )
