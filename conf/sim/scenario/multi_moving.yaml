# The multi-object scene (multi.yaml, same six objects) seen from a moving robot: it flies a
# circle of radius 1 m around the origin (30 s a lap, 0.21 m/s) keeping its heading along +x
# up to a yaw wobble of +-20 deg (12 s period), and tilts up to 4 deg in roll and pitch.
description: the multi-object scene from a robot flying a circle, yawing and tilting
duration: 60.0
rate_hz: 20.0
noise_sd: 0.01
robot:
  trajectory: {type: circle, centre: [0.0, 0.0], radius: 1.0, period: 30.0, phase_deg: -90, orientation: fixed}
  yaw_deg: 0.0
  yaw: {amplitude_deg: 20.0, period: 12.0}
  z: 1.2
  roll: {amplitude_deg: 4.0, period: 3.0}
  pitch: {amplitude_deg: 4.0, period: 3.7, phase_deg: 90}
objects:
  - {id: 0, name: barrel, rx: 0.3, ry: 0.3, trajectory: {type: static, position: [5.5, 1.0]}}
  - {id: 1, name: crate, rx: 0.6, ry: 0.25, psi_deg: 20, trajectory: {type: static, position: [6.5, -1.5]}}
  - {id: 2, name: turnstile, rx: 0.5, ry: 0.2, psi_deg: 0, turn_rate_deg: 30, trajectory: {type: static, position: [4.0, -3.0]}}
  - id: 3
    name: orbiter
    rx: 0.35
    ry: 0.175
    psi_deg: 45
    trajectory: {type: circle, centre: [3.5, 0.0], radius: 1.0, period: 20.0, phase_deg: 180, orientation: fixed}
  - id: 4
    name: walker_near
    rx: 0.25
    ry: 0.15
    psi_deg: 90
    trajectory: {type: linear, start: [1.6, -3.0], velocity: [0.0, 0.8], span: 7.5, orientation: path}
  - id: 5
    name: walker_far
    rx: 0.25
    ry: 0.15
    psi_deg: 90
    trajectory: {type: linear, start: [8.0, 3.5], velocity: [0.0, -0.7], span: 10.0, orientation: path}
