"""PR2 (3,0) carries its gripper past a pole; obstacle and joint-limit potentials."""

import sys

from wbc.scenarios.script import main

EE_GAIN = 4.0  # [1/s] gripper task gain
OBSTACLE_GAIN = 0.02  # [1/s per 1/m^3] obstacle (FIRAS) potential gain
JOINT_LIMIT_GAIN = 2.0  # [1/s] joint-limit potential gain

if __name__ == "__main__":
    sys.exit(
        main(
            "past_the_pole",
            ee_gain=EE_GAIN,
            obstacle_gain=OBSTACLE_GAIN,
            joint_limit_gain=JOINT_LIMIT_GAIN,
        )
    )
