# Objects that stay half-hidden behind nearer static ones (people standing behind a barrel, a
# box against a pillar): each static object behind an occluder shows the sensor a different
# share of itself for the whole run, and a walker paces behind a row of them, cut off in most
# scans. Numbers chosen by ellipsemap; m, deg, s. No two objects touch; all stay within 10 m
# and +-135 deg of the sensor (tests/test_sim.py checks the hidden shares it promises).
description: static objects half-hidden behind nearer ones for the whole run, a walker pacing behind them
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
  - {id: 0, name: barrel, rx: 0.3, ry: 0.3, trajectory: {type: static, position: [3.0, 0.8]}}
  - {id: 1, name: person_behind_barrel, rx: 0.27, ry: 0.11, psi_deg: 60, trajectory: {type: static, position: [5.8, 2.32]}}
  - {id: 2, name: pillar, rx: 0.2, ry: 0.2, trajectory: {type: static, position: [2.5, -1.0]}}
  - {id: 3, name: box_behind_pillar, rx: 0.4, ry: 0.25, psi_deg: 10, trajectory: {type: static, position: [5.0, -1.46]}}
  - {id: 4, name: crate, rx: 0.45, ry: 0.2, psi_deg: 90, trajectory: {type: static, position: [4.0, 3.5]}}
  - {id: 5, name: person_behind_crate, rx: 0.25, ry: 0.15, psi_deg: 0, trajectory: {type: static, position: [6.0, 4.53]}}
  - id: 6                    # paces behind the barrel and the pillar, 0.6 m/s, y 2.5 <-> -2.5
    name: walker_behind
    rx: 0.25
    ry: 0.15
    psi_deg: 90
    trajectory: {type: linear, start: [7.5, 2.5], velocity: [0.0, -0.6], span: 5.0, orientation: path}
