"""Bridges between the LCM bus and robot hardware, mocap and cameras (see README.md), by role:

* here, the drivers: one entry module per program, named after it without ``hhr-``
  (``hhr-serial-bridge`` -> ``serial_bridge``, ``hhr-odrive-bridge`` -> ``odrive_bridge``,
  ``hhr-natnet`` -> ``natnet``, ``hhr-joint-merge`` -> ``joint_merge``, ``hhr-aruco`` -> ``aruco``),
  and the links they are handed (``serial_link``);
* ``codecs``: what goes over each link, as pure functions and small classes without I/O (the hhr
  serial protocol, ODrive's ASCII protocol, NatNet, the clock mapping, the nozzle masks, the ArUco pose);
* ``sims``: the simulated devices that stand in for the hardware in the tests, the benches and
  hhr-sim-hw (``hhr-odrive-sim``, the simulated Motive, the rendered ArUco clip).

Modules are imported by name (``from hhr.bridges.codecs import clock_sync``) so that a
process loads only what it needs (OpenCV only for hhr-aruco).
"""
