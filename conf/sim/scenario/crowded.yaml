# A crowded scene, the case segmentation cannot cut: objects that touch (a crate 2 cm from a barrel,
# three people standing 4 cm apart), two people walking shoulder to shoulder 3 cm apart, and a third
# walking the other way in front of them, crossing them in the sensor's view. Numbers chosen by
# ellipsemap; m, deg, s. No two objects overlap; all stay within 10 m and +-135 deg of the sensor.
description: touching and crossing objects, people shoulder to shoulder, hovering robot
duration: 60.0
rate_hz: 20.0
noise_sd: 0.01
robot:
  trajectory: {type: static, position: [0.0, 0.0]}
  yaw_deg: 0.0
  z: 1.0
  roll: {amplitude_deg: 2.0, period: 4.0}                 # hovering wobble
  pitch: {amplitude_deg: 2.0, period: 5.0, phase_deg: 90}
objects:
  - {id: 0, name: barrel, rx: 0.3, ry: 0.3, trajectory: {type: static, position: [4.0, 1.0]}}
  - {id: 1, name: crate_at_barrel, rx: 0.45, ry: 0.2, psi_deg: 0, trajectory: {type: static, position: [4.0, 0.48]}}
  - {id: 2, name: standing_left, rx: 0.25, ry: 0.15, psi_deg: 90, trajectory: {type: static, position: [7.0, 3.0]}}
  - {id: 3, name: standing_middle, rx: 0.25, ry: 0.15, psi_deg: 90, trajectory: {type: static, position: [7.0, 3.54]}}
  - {id: 4, name: standing_right, rx: 0.25, ry: 0.15, psi_deg: 90, trajectory: {type: static, position: [7.0, 4.08]}}
  - id: 5                    # with walker_pair_b, 0.6 m/s away and back, shoulders 3 cm apart
    name: walker_pair_a
    rx: 0.25
    ry: 0.15
    psi_deg: 0
    trajectory: {type: linear, start: [3.0, -1.0], velocity: [0.6, 0.0], span: 5.0, orientation: path}
  - id: 6
    name: walker_pair_b
    rx: 0.25
    ry: 0.15
    psi_deg: 0
    trajectory: {type: linear, start: [3.0, -1.33], velocity: [0.6, 0.0], span: 5.0, orientation: path}
  - id: 7                    # across, in front of the pair: crosses them in the view
    name: walker_crossing
    rx: 0.25
    ry: 0.15
    psi_deg: -90
    trajectory: {type: linear, start: [2.2, 1.0], velocity: [0.0, -0.5], span: 4.0, orientation: path}
