# Driving command for a car-like vehicle with Ackermann steering.
#
# Units are SI. A zero rate (steering_angle_velocity, acceleration, jerk)
# asks the driver to reach the set point as fast as it can.

float32 steering_angle           # desired virtual steering angle [rad], positive to the left
float32 steering_angle_velocity  # desired rate of change of the steering angle [rad/s]

float32 speed                    # desired forward speed [m/s]
float32 acceleration             # desired acceleration [m/s^2]
float32 jerk                     # desired jerk [m/s^3]
