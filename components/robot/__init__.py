"""HECTOR's robot description: the URDF, its generator and the numpy kinematics read from it.

Shared knowledge of the robot (like a ROS ``robot_description``), used by the dynamics (DART
loads the URDF) and by walknet (leg kinematics) alike, so that no component imports another.
"""
