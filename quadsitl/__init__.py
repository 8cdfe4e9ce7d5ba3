"""quadsitl: a MAVLink SITL quadrotor simulator built on a 12-state Quad(+) model and its PID controller."""

__version__ = "0.1.0"
