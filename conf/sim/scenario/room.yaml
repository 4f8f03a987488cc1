# Ellipses in a walled room (walls are vertical planes over segments, cast with occlusion):
# a rectangle x in [-2, 8.5], y in [-4.5, 4.5] m around a hovering, slightly tilting LIDAR at
# the origin (farthest corner 9.6 m: every wall return is inside the 10 m window). Four of
# multi.yaml's objects; the walls are what a segmenter must not call ellipses.
description: four ellipses in a rectangular room, hovering robot
duration: 60.0
rate_hz: 20.0
noise_sd: 0.01
robot:
  trajectory: {type: static, position: [0.0, 0.0]}
  z: 1.0
  roll: {amplitude_deg: 2.0, period: 4.0}
  pitch: {amplitude_deg: 2.0, period: 5.0, phase_deg: 90}
walls:
  - {points: [[-2.0, -4.5], [8.5, -4.5], [8.5, 4.5], [-2.0, 4.5]], closed: true}
objects:
  - {id: 0, name: barrel, rx: 0.3, ry: 0.3, trajectory: {type: static, position: [5.5, 1.0]}}
  - {id: 2, name: turnstile, rx: 0.5, ry: 0.2, turn_rate_deg: 30, trajectory: {type: static, position: [4.0, -3.0]}}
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
