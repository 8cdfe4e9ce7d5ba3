"""The autopilot behind the MAVLink links, sans-I/O: per vehicle its modes, setpoints, commands,
parameter protocol, missions, health and telemetry (`simulator.Simulator`), and the one runner on
simulated time that drives it (`runner.Runner`)."""
