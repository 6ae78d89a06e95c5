# Parameters of the plant node (ROS 2 params-file format; override with --ros-args -p name:=value).
# Defaults = vscl_rig/rig/core/params.py (regenerate with params_file_text); 'run time: yes' parameters may be changed while it runs.
/**:
  ros__parameters:
    # plant model file (.npz from `vscl-rig build`); required
    model_file: ""
    # integration step rate (simulation time), Hz
    rate_hz: 1000.0
    # 'rfa' (Roger model with lag states, default) or 'frozen_k' (k of the critical p-k mode at each V)
    aero_model: "rfa"
    # /clock publication rate in simulation time (0 = every step)
    clock_rate_hz: 100.0
    # simulated seconds per wall second in real-time mode
    real_time_factor: 1.0
    # wait for the controller's command and the tunnel's airspeed each step
    lockstep: false
    # SCHED_RR priority of the node's thread, its other threads one below (1-99; 0 = normal scheduling; needs CAP_SYS_NICE, else a warning)
    real_time_priority: 0
    # CPUs the node's threads run on, e.g. '0' or '0,2-3' (empty: any)
    cpu_affinity: ""
    # lockstep: wall time to wait for a command/airspeed before treating it as stale
    lockstep_timeout_s: 1.0
    # lockstep: wall time to wait for the first command
    startup_timeout_s: 60.0
    # wall time to wait before the first step for the first airspeed and the subscribers; then the plant ends with one error line naming what it waited for, exit code 5 (0 = no limit; `vscl-rig up` sets 0: its --startup-timeout bounds the start)
    prestart_timeout_s: 120.0
    # wait until /plant/state and /plant/tip_displacement have this many subscribers each before step 1 (sensor, tunnel; +1 per recorder or probe that must not miss the start)
    start_min_subscribers: 1
    # ... and /clock this many (no rig node subscribes to it; `vscl-rig up --record` sets 1: the recorder)
    clock_min_subscribers: 0
    # real-time: a command older than this (wall s) is stale and the actuator voltage goes to zero (run time: yes)
    command_timeout_s: 0.05
    # airspeed resolution of the cached discretisations (0 = exact: rediscretise whenever V changes)
    airspeed_quantum_m_s: 0.01
    # initial tip displacement of the disturbance shape, m
    initial_disturbance_m: 0.001
    # 'flutter' (critical eigenvector at the flutter speed), 'modeN' or 'none'
    initial_disturbance_shape: "flutter"
    # white tip-force disturbance, rms N per step (run time: yes)
    tip_force_noise_rms_n: 1.0
    # seed of the tip-force noise (numpy default_rng)
    noise_seed: 1
    # the rig's tip exciter: rectangular tip-force pulses of this amplitude, random sign, for identification (0 = none; any plate, with or without patches) (run time: yes)
    tip_excitation_pulse_n: 0.0
    # the rig's tip exciter: white random tip force, rms N per step (0 = none; adds to the pulses and to the disturbance noise) (run time: yes)
    tip_excitation_rms_n: 0.0
    # width of the tip exciter's pulses, s
    tip_excitation_pulse_width_s: 0.005
    # mean interval of the tip exciter's pulses, s (each drawn from 0.75-1.25 x; at least 4 widths)
    tip_excitation_pulse_period_s: 0.5
    # seed of the tip exciter (numpy default_rng)
    tip_excitation_seed: 5
    # tip displacement treated as divergence (state frozen, rig trips)
    divergence_limit_m: 1.0
    # wall time between /diagnostics messages
    diagnostics_period_s: 0.2
    # real time, after a host pause: 'slip' (simulation time pauses with the host, the plant waits for a late command) or 'catch_up' (missed steps integrated with the held command)
    time_policy: "slip"
    # slip: longest wall-time wait for a late command before going on with the held one
    slip_max_wait_s: 0.5
    # /plant/tip_force above this magnitude is refused, N
    max_tip_force_n: 1000.0
    # /plant/tip_impulse above this magnitude is refused, N s
    max_tip_impulse_n_s: 10.0
    # fault scenario YAML (see vscl_rig/rig/core/faults.py; empty = none; /rig/fault adds faults at run time)
    faults_file: ""
    # publish /diagnostics and /rig/events only once /diagnostics has this many subscribers (0 = at once; `vscl-rig up --record` sets 3: launcher, tunnel, recorder)
    diagnostics_min_subscribers: 0
    # comma-separated node names that must be among the subscribers of the start-gated publishers before the first message; 'name@/topic' requires it on that topic only (empty = none; `vscl-rig up --record` sets 'recorder', a lockstep monitor adds 'monitor' where it subscribes)
    start_required_subscribers: ""
