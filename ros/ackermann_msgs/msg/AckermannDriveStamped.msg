# An AckermannDrive command with a time stamp and a frame.

std_msgs/Header header  # when the command was issued, and the frame it refers to
AckermannDrive drive    # the command
