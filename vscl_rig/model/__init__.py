"""ROS-free physics core: config -> mesh -> plate FE -> modes -> aerodynamics -> flutter -> state space."""
