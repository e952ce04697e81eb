"""A (1,2) base steers both wheels towards a target, then reaches it."""

import sys

from wbc.scenarios.script import main

EE_GAIN = 4.0  # [1/s] gripper task gain
STEERING_GAIN = 3.0  # [1/s] steering task gain

if __name__ == "__main__":
    sys.exit(main("steer_and_reach", ee_gain=EE_GAIN, steering_gain=STEERING_GAIN))
