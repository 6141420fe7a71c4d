"""vpbo on a ROS 2 car: the driving node (``vpbo drive``) and the simulator node (``vpbo sim-node``).

The optional extra ``ros`` (or a ROS 2 installation, Humble or later, with ``ackermann_msgs``)
provides rclpy and the messages; importing these modules needs neither, only running a node does.

* :mod:`~vpbo.integrations.ros2.settings`: every setting of both nodes, each a ROS parameter with
  a documented default (:class:`DriveSettings`, :class:`SimNodeSettings`).
* :mod:`~vpbo.integrations.ros2.safety`: the driving node's enable, hold and speed limits
  (:class:`Supervisor`, :func:`limit_speed`).
* :mod:`~vpbo.integrations.ros2.odometry`: odometry to the controller's observation (pose
  point, yaw, the steering estimate).
* :mod:`~vpbo.integrations.ros2.laps`: lap counting, the Table II figures per lap, the lap log.
* :mod:`~vpbo.integrations.ros2.drive`: the driving node (:func:`run_drive`).
* :mod:`~vpbo.integrations.ros2.simnode`: the simulator node (:func:`run_sim_node`).
"""

from vpbo.integrations.ros2.drive import DriveNode, load_drive, run_drive
from vpbo.integrations.ros2.laps import LapCounter, RunRecorder
from vpbo.integrations.ros2.safety import Mode, Supervisor, limit_speed
from vpbo.integrations.ros2.settings import DriveSettings, SimNodeSettings, parameter_docs
from vpbo.integrations.ros2.simnode import SimNode, run_sim_node

__all__ = [
    "DriveNode", "DriveSettings", "LapCounter", "Mode", "RunRecorder", "SimNode", "SimNodeSettings",
    "Supervisor", "limit_speed", "load_drive", "parameter_docs", "run_drive", "run_sim_node",
]
