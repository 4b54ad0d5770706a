"""What ROS viewing tools (RViz, Foxglove, robot_state_publisher) expect of the nodes: the robot's URDF
on /robot_description, every link on /tf and /tf_static (robot_model.py), the controller's markers
(markers.py)."""
