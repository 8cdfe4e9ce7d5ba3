"""The SITL server: vehicles that fly the compiled kernel, spoken to over MAVLink."""
