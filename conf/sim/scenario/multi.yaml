# Multi-object scene (the paper's qualitative one, docs/paper.md "Simulation"): static and moving
# ellipses that cross and occlude each other, seen by a hovering LIDAR at the origin looking
# along +x that tilts a little (so the horizontal projection downstream has work to do).
# Numbers chosen by ellipsemap (the paper gives none); m, deg, s. Objects never touch each
# other; all stay within 10 m and +-135 deg of the sensor; over the 60 s every object but the
# nearest walker is hidden behind another, partly or wholly, for a while (10 to 50 % of the
# scans; tests/test_sim.py checks all three).
description: six static and moving ellipses crossing and occluding each other, hovering robot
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
  - {id: 0, name: barrel, rx: 0.3, ry: 0.3, trajectory: {type: static, position: [5.5, 1.0]}}
  - {id: 1, name: crate, rx: 0.6, ry: 0.25, psi_deg: 20, trajectory: {type: static, position: [6.5, -1.5]}}
  - id: 2                    # spins in place at 30 deg/s
    name: turnstile
    rx: 0.5
    ry: 0.2
    psi_deg: 0
    turn_rate_deg: 30
    trajectory: {type: static, position: [4.0, -3.0]}
  - id: 3                    # the paper's object: keeps its orientation on a 1 m circle, 20 s a lap
    name: orbiter
    rx: 0.35
    ry: 0.175
    psi_deg: 45
    trajectory: {type: circle, centre: [3.5, 0.0], radius: 1.0, period: 20.0, phase_deg: 180, orientation: fixed}
  - id: 4                    # a person walking across in front of everything, 0.8 m/s, y -3 <-> 3
    name: walker_near
    rx: 0.25
    ry: 0.15
    psi_deg: 90              # shoulders across the direction of motion
    trajectory: {type: linear, start: [1.6, -3.0], velocity: [0.0, 0.8], span: 7.5, orientation: path}
  - id: 5                    # a person walking behind the barrel and the crate, 0.7 m/s, y 3.5 <-> -3.5
    name: walker_far
    rx: 0.25
    ry: 0.15
    psi_deg: 90
    trajectory: {type: linear, start: [8.0, 3.5], velocity: [0.0, -0.7], span: 10.0, orientation: path}
