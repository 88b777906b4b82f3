# ROS 2 parameters of the flexride_sim node with the paper's flexible vehicle (Table 4).
#   ros2 run flexride_ros sim --ros-args --params-file config/sim.yaml
#   flexride sim --ros-args --params-file config/sim.yaml
# ROS parameters are strictly typed: write floats with a decimal point (the node also
# accepts an integer for a float parameter given in a file).
flexride_sim:
  ros__parameters:
    vehicle:
      mass: 603.043            # kg
      length: 4.25             # m, spring to spring (= wheelbase)
      youngs_modulus: 210.0e+9 # Pa
      area_moment: 2.6e-05     # m^4
      density: 7850.0          # kg/m^3
    suspension:
      front: {stiffness: 35000.0, damping: 2570.0}   # N/m, N s/m (damping is dynamic)
      rear: {stiffness: 32000.0, damping: 2480.0}
    model:
      type: flexible
      flexible_modes: 0        # 0: automatic, the fewest within the issue-14 tolerances (docs/convergence.md); the paper kept 2
      structural_damping: 0.0  # modal damping ratio of the bending modes (dynamic)
      basis: augmented
    output:
      stations: [0.0, 0.425, 0.85, 1.275, 1.7, 2.125, 2.55, 2.975, 3.4, 3.825, 4.25]  # m from the front
      seats: [1.5, 2.8]        # m from the front: body_acceleration = [cg, seat_0, seat_1]
    rate_hz: 1000              # Hz (read-only)
    duration: 0.0              # s, 0 = until shutdown
    publish_clock: false
    road:
      source: iso8608          # topic | iso8608 | bump | sine | csv | mcap
      speed: 20.0              # m/s (dynamic)
      rear_from_front: false
      iso8608: {class: C, seed: 1, length: 2000.0}
      bump: {height: 0.05, length: 0.5, start: 5.0}
      sine: {amplitude: 0.01, wavelength: 5.0}
      file: ''                 # csv / mcap road file
      mcap: {front_topic: /road/front, rear_topic: /road/rear}
    record:
      path: ''                 # MCAP file, '' = off
      flush_interval: 0.5
    rerun:
      mode: 'off'              # off | save | spawn | connect | serve
      path: ''
      url: rerun+http://127.0.0.1:9876/proxy
      rate_hz: 30.0
    marker:
      exaggeration: 100.0
      frame_id: base_link
      rate_hz: 30.0
