# Parameters of the `sim` node (node name maglev_sim), ROS params-file layout:
#   sim --ros-args --params-file config/sim_params.yaml      (ros2 run maglev_sim_ros sim ...)
# The values are the defaults: Shanghai Transrapid at 300 km/h, built-in controller.
# Units SI. Read-only (structural) parameters are marked (ro); docs/ros_interface.md explains all.
maglev_sim:
  ros__parameters:
    scenario: transrapid_shanghai   # (ro) preset name or path of a scenario YAML
    sections: 0                     # (ro) train sections, 1-10 (0: the scenario's own; transrapid_shanghai 1)
    solver: mem                     # (ro) mem (moving frame, infinite line) | fem (needs duration > 0)
    kernel: auto                    # (ro) auto | numba (compiled step) | numpy (reference)
    mode: realtime                  # (ro) realtime | lockstep | fast
    pipeline: auto                  # (ro) fast: auto | always | never (the core in a process of its own, one step ahead)
    receive_priority: idle          # (ro) realtime: idle | normal (DDS receive threads and the command intake yield to the step loop)
    controller: internal            # internal | external (lockstep needs external)
    duration: 0.0                   # (ro) s of sim time, then exit; 0 = until stopped
    speed: 83.33333333333333        # m/s initial; at run time: target speed
    max_speed: 140.0                # m/s; faster speed commands are refused
    max_acceleration: 1.0           # m/s^2 limit on speed increases
    max_deceleration: 0.0           # m/s^2 limit on speed decreases; 0 = max_acceleration
    speed_profile: ""               # (ro) a trip: CSV/YAML of (position_m|time_s, speed_m_s), or shanghai_trip
    faults: ""                      # (ro) a YAML fault schedule (core/sensing/faults.py); empty: none
    dt: 0.001                       # (ro) s physics step
    publish_rate: 0.0               # Hz of the state topics (0 = every step); /clock is every step
    command_timeout: 0.1            # s (wall clock) without a valid current command
    lockstep_timeout: 5.0           # s (wall clock) lockstep waits for each step's answer
    on_command_timeout: internal    # internal | hold | stop
    current_limits: [0.0, 100.0]    # (ro) A [i_min, i_max]; commands outside are clamped
    on_fault: ""                    # stop | reset | exit (code 3) | "" = exit if duration > 0, else stop
    max_gap: 0.05                   # m; a larger gap is a diverging state
    diagnostics_period: 1.0         # s between /diagnostics messages
    comfort_window: 10.0            # s: the diagnostics' ride comfort is of the trailing window
    comfort_history: 300.0          # (ro) s of history for the final ride comfort (summary)
    record: ""                      # (ro) MCAP file to record to (rosbag2 form); "" = no recording
    record_overwrite: false         # (ro) replace an existing record file; false: exit 2 instead
    # sensors and coils (ideal by default: every figure of the ideal model holds)
    sensor.gap_noise_std: 0.0       # (ro) m, white noise on the gap reading
    sensor.gap_bias: 0.0            # (ro) m, offset of the gap reading
    sensor.gap_resolution: 0.0      # (ro) m, quantisation step of the gap reading (0 = none)
    sensor.sample_rate: 0.0         # (ro) Hz sample-and-hold (0 = every step; else 1/(k dt))
    sensor.latency: 0.0             # (ro) s, delay of every reading (whole steps)
    sensor.velocity_noise_std: 0.0  # (ro) m/s, on gap rate and magnet velocity
    sensor.accel_noise_std: 0.0     # (ro) m/s^2, on the magnet acceleration
    sensor.seed: 0                  # (ro) seed of the sensor noise
    actuator.model: ideal           # (ro) ideal | current_loop | voltage (volts on voltage_commands)
    actuator.current_time_constant: 0.005  # (ro) s, current_loop lag
    actuator.coil_resistance: 1.0   # (ro) ohm, voltage
    actuator.leakage_inductance: 0.2  # (ro) H, voltage: added to L(h) = 2 K0 / h
    actuator.voltage_limit: 800.0   # (ro) V, voltage
    actuator.inner_time_constant: 0.005  # (ro) s, voltage + internal controller: inner current loop
    scene_rate: 30.0                # (ro) Hz of wall time of the scene markers (0 = off)
    scene_exaggeration: 1000.0      # (ro) factor on drawn deflections and gap changes
