"""What goes over the bridges' links, without I/O: ``protocol`` (the hhr serial protocol, generated
from firmware/protocol/schema.toml), ``clock_sync`` (host <-> device clock from PING/PONG),
``nozzles`` (the inkjet row's masks), ``odrive_ascii`` (ODrive 0.5.6's ASCII protocol), ``natnet``
(OptiTrack NatNet 3.0-4.2), ``aruco_track`` (the robot's pose from an ArUco board)."""
