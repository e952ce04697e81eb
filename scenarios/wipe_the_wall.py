"""TIAGo Pro (3,0) approaches a wall, presses, wipes at 10 N, releases and retreats."""

import sys

from wbc.scenarios.script import main

TARGET_FORCE = 10.0  # [N] normal force held while wiping
EE_GAIN = 6.0  # [1/s] gripper pose task gain (torque level: kp = 36 1/s^2)
FORCE_GAIN = 8.0  # [1/s] force task gain (kp = 64 1/s^2)

if __name__ == "__main__":
    sys.exit(
        main(
            "wipe_the_wall",
            target_force=TARGET_FORCE,
            ee_gain=EE_GAIN,
            force_gain=FORCE_GAIN,
        )
    )
