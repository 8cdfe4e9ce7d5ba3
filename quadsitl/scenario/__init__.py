"""Offline scenarios: a timeline of setpoint steps flown by one vehicle, with the paper's as `paper`."""
