# The paper's simulation family (docs/paper.md, "Simulation"; Tables VI-IX): one elliptical cylinder
# on a circular path, a hovering LIDAR at the origin looking along +x (world = sensor frame in
# the plane). Baseline: rx = 0.35 m, rx/ry = 2, psi = 45 deg, trajectory 1.
#
# The paper does not give the path's radius, speed or distance; ellipsemap chooses:
#   - every trajectory is a circle of radius 1 m whose centre is 3 m from the sensor, one lap
#     in 20 s counter-clockwise (0.314 m/s, 18 deg/s), starting at the point nearest the sensor;
#     the object's centre stays 2 to 4 m away, all of it within 1.5 to 4.5 m (range window
#     [0.1, 10] m) and within +-125 deg of the x axis (field of view +-135 deg), for every sweep;
#   - trajectory 1 is in front (centre at bearing 0), 2 to the right (bearing -90 deg),
#     3 to the left (bearing +90 deg);
#   - the object keeps its world orientation while it moves (orientation: fixed, no own turn):
#     psi is constant over the run, as Table VI's fixed psi suggests, so w = 0;
#   - 60 s = three laps at the sensor's 20 Hz (1200 scans), range noise sd 0.01 m (the dataset's);
#   - the robot hovers level at 1 m (no tilt: a clean reproduction; override robot.roll /
#     robot.pitch, e.g. {amplitude_deg: 2, period: 4}, to exercise the horizontal projection).
description: one ellipse on a circle 3 m in front of a hovering LIDAR (the paper's baseline)
duration: 60.0
rate_hz: 20.0
noise_sd: 0.01
robot:
  trajectory: {type: static, position: [0.0, 0.0]}
  yaw_deg: 0.0
  z: 1.0
objects:
  - id: 0
    name: ellipse
    rx: 0.35          # m (Table VII sweeps it)
    ratio: 2          # rx / ry, so ry = 0.175 m (Table VIII sweeps it)
    psi_deg: 45       # world orientation of the x axis (Table VI sweeps it)
    trajectory: 1     # a key of `trajectories` below (Table IX sweeps it)
trajectories:
  1: {type: circle, centre: [3.0, 0.0], radius: 1.0, period: 20.0, phase_deg: 180, orientation: fixed}   # in front
  2: {type: circle, centre: [0.0, -3.0], radius: 1.0, period: 20.0, phase_deg: 90, orientation: fixed}   # right side
  3: {type: circle, centre: [0.0, 3.0], radius: 1.0, period: 20.0, phase_deg: -90, orientation: fixed}   # left side
sweeps:
  table6: {set: objects.0.psi_deg, label: psi, values: [0, 30, -30, 45, -45, 60, -60, 90, -90]}
  table7: {set: objects.0.rx, label: rx, values: [0.1, 0.2, 0.3, 0.35, 0.4, 0.5]}
  table8: {set: objects.0.ratio, label: ratio, values: [1, 2, 3, 4, 5]}
  table9: {set: objects.0.trajectory, label: trajectory, values: [1, 2, 3]}
