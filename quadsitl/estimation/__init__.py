"""State estimation: what the controller and the autopilot believe the state is."""
