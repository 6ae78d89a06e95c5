"""ROS-free logic of the rig nodes (importable from a notebook; the nodes are thin shells over it).

- :mod:`.params`: parameter specifications and validation of every node.
- :mod:`.plant_sim`: exact-ZOH plant stepper with per-airspeed discretisation cache, range clamping,
  divergence guard, stale-command timeout and disturbances.
- :mod:`.timing`: absolute-deadline scheduling arithmetic and jitter statistics.
- :mod:`.tunnel_logic`: ramp-profile interpreter, set-point rate limit and safety-trip latch.
- :mod:`.sensor_model`: AFC sensor voltages (Cs q + seeded noise + ADC) and sample-rate decimation.
- :mod:`.controller_law`: observer + gain-scheduled state feedback, saturation, watchdog.
"""
