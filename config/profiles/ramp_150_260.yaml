description: "default rig experiment: hold 150 m/s for 1 s, ramp through the bkwd1 flutter speed to 260 m/s at 2 m/s^2, hold 2 s"
initial_airspeed_m_s: 150.0
segments:
  - hold: {duration_s: 1.0}
  - ramp: {to_m_s: 260.0, rate_m_s2: 2.0}
  - hold: {duration_s: 2.0}
