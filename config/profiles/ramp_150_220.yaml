description: "default rig experiment (closed loop): hold 150 m/s for 1 s, ramp through the bkwd1 flutter speed (198.5 m/s) to 220 m/s (1.11 x flutter) at 2 m/s^2, hold 3 s"
initial_airspeed_m_s: 150.0
segments:
  - hold: {duration_s: 1.0}
  - ramp: {to_m_s: 220.0, rate_m_s2: 2.0}
  - hold: {duration_s: 3.0}
