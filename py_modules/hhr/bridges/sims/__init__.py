"""Simulated devices, each imitating a named firmware or server version: ``odrive_sim``
(hhr-odrive-sim: ODrive v3.6, firmware 0.5.6), ``motive_sim`` (Motive's NatNet server),
``aruco_clip`` (the rendered camera clip in data/aruco_clip). The serial firmware's simulator is
the firmware itself built for the host (hhr-fw-sim, firmware/); ``fw_sim`` runs it on a pty with
hhr-serial-bridge against it."""
