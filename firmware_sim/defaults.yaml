# firmware_sim defaults: the simulated link controller and its actuator. SI units throughout
# (m, m/s, m/s^2, s, N, Pa, kg). A config file given with --config (or to
# load_firmware_config) overrides any subset of these keys; unknown keys are an error.
# The paper (Zuo, Wu, Gruver) gives only "electro-hydraulic actuators" and a 0.6/0.8 m rig;
# the figures below are those of a typical servo-valve cylinder of that size, chosen here.

actuator: hydraulic          # hydraulic (the paper's leg) or ballscrew (electric alternative)

hydraulic:
  supply_pressure: 21.0e+6   # Pa, pump pressure at the servo valve
  piston_area: 1.2e-3        # m^2, effective cylinder area (about a 40 mm bore)
  rated_velocity: 0.25       # m/s, no-load speed at full spool opening
  valve_time_constant: 0.003 # s, first-order lag of the spool (about 50 Hz bandwidth)
  mechanical_time_constant: 0.004  # s, oil column + moving mass, as a first-order lag
  velocity_saturation: 0.20  # m/s, the pump's flow limit
  coulomb_friction: 300.0    # N, seal friction
  viscous_friction: 2000.0   # N s/m
  load_force: 2500.0         # N, the leg's share of the platform weight (pushes it shorter)

ballscrew:
  rated_velocity: 0.25       # m/s, linear speed at full speed demand
  velocity_time_constant: 0.002  # s, servo amplifier's velocity loop
  max_force: 8000.0          # N, motor peak torque as thrust on the screw
  moving_mass: 150.0         # kg, reflected rotor inertia + screw + leg share
  coulomb_friction: 150.0    # N
  viscous_friction: 500.0    # N s/m
  load_force: 2500.0         # N, pushes the leg shorter

stroke:                      # hard end stops of the actuator (extension, m)
  minimum: -0.305
  maximum: 0.330

encoder:
  resolution: 1.0e-6         # m per count
  noise: 3.0e-7              # m, standard deviation ahead of the quantiser

control:                     # position loop, see firmware_sim/control.py
  kp: 100.0                  # 1/s
  ki: 500.0                  # 1/s^2
  kd: 0.3                    # (m/s)/(m/s), on the velocity error
  kff: 1.0                   # velocity feed-forward gain
  kaff: 0.006                # s, acceleration feed-forward (the valve + cylinder lag)
  max_velocity: 0.15         # m/s, velocity demand limit
  u_max: 1.0                 # output saturation (normalised valve opening / speed demand)
  integral_limit: 0.02       # m/s, integrator clamp (anti-windup)
  integral_band: 0.0002      # m, integrate only while |error| is below this (no step wind-up)
  velocity_filter: 0.002     # s, encoder-derivative filter

limits:                      # protections; each trips to STOPPING -> FAULT
  stroke_min: -0.295         # m, soft stroke limit (setpoints beyond it trip STROKE_LIMIT)
  stroke_max: 0.320          # m
  overtravel: 0.002          # m, measured position this far beyond a soft limit trips too
  velocity: 0.18             # m/s, measured speed above it trips VELOCITY_LIMIT; setpoints faster are refused
  following_error: 0.005     # m, |setpoint - measured| above it trips FOLLOWING_ERROR
  encoder_jump: 0.002        # m, a reading this far from the last one in 1 ms trips ENCODER
  deceleration: 2.0          # m/s^2, controlled stop (STOPPING) and homing acceleration
  homing_speed: 0.02         # m/s
  setpoint_acceleration: 10.0  # m/s^2, a setpoint whose velocity changes faster than this from the point
                             # before it is refused as implausible
  setpoint_jump: 0.0002      # m, slack on the distance a point may lie from the one before it
                             # (velocity * time between them + this), for the host's vision corrections
  e2e_error_limit: 10        # the setpoint stream is degraded when more than this many frames on the node's
                             # setpoint id fail their checks within e2e_window while fewer than half the
                             # expected setpoints pass: E2E_ERRORS
  e2e_window: 0.1            # s

timing:
  control_period: 0.001      # s, the position loop's step (1 kHz): the node's own clock
  sync_period: 0.005         # s, the host's SYNC (lockstep: one SYNC advances this much)
  heartbeat_period: 0.1      # s
  heartbeat_stagger: 0.016   # s, node n sends its heartbeats (n - 1) x this after node 1's (no in-phase bursts)
  diagnostic_period: 0.5     # s, DIAGNOSTIC frames, half a stagger after the node's heartbeat
  boot_time: 0.05            # s, BOOT -> DISABLED (plus the stagger), announced by the first heartbeat
  host_heartbeat_timeout: 0.3  # s, without a host heartbeat (or a SYNC): HOST_HEARTBEAT_TIMEOUT
  setpoint_timeout: 0.2      # s, ENABLED without a first setpoint for this long: SETPOINT_TIMEOUT
  max_lead: 1.0              # s, a setpoint further ahead of the node's clock than this is refused
  buffer_points: 64          # setpoints the node buffers (64 x 5 ms = 320 ms)
  stop_settle: 0.01          # s, STOPPING holds this long at zero speed before closing the valve
  interpolation: cubic       # cubic (Hermite through the points' positions and velocities) or linear
