"""The physics of one vehicle, a stage per module: actuators, rigid body, ground contact."""
