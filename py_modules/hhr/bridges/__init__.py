"""Bridges between the LCM bus and robot hardware, mocap and cameras (see README.md).

Processes: ``serial_bridge`` (hhr-serial-bridge), ``odrive_bridge`` (hhr-odrive-bridge),
``natnet_bridge`` (hhr-natnet), ``aruco_process`` (hhr-aruco); the math lives in
``protocol``, ``clock_sync``, ``nozzles``, ``odrive_ascii``, ``natnet`` and ``aruco_track``.
Modules are imported by name (``from hhr.bridges import clock_sync``) so that a
process loads only what it needs (OpenCV only for hhr-aruco).
"""
