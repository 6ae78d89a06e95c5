description: "open-loop flutter search: hold 150 m/s for 1 s, ramp to 240 m/s at 2 m/s^2, hold 1 s"
initial_airspeed_m_s: 150.0
segments:
  - hold: {duration_s: 1.0}
  - ramp: {to_m_s: 240.0, rate_m_s2: 2.0}
  - hold: {duration_s: 1.0}
