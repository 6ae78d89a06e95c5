"""vscl_rig: emulated flutter-suppression wind-tunnel rig for VSCL plates with AFC patches.

The physics core lives in :mod:`vscl_rig.model` and never imports ROS; the ROS 2 nodes in
:mod:`vscl_rig.rig` are thin shells around it.
"""

__version__ = "0.1.0"
