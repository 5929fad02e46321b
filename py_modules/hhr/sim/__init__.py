"""The simulated world: a person's hand moving the robot body, the body's IMU,
the motion capture, and the robot's actuators. ``world`` is the pure model;
``process`` is ``hhr-sim``, which publishes it on the bus."""
from hhr.sim.world import SimConfig, World

__all__ = ["SimConfig", "World"]
