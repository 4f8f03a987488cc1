# What the runtime accepts.
geometry_mismatch: resample   # a scan of another LIDAR: resample (by angle onto the model's beams) | refuse
calibration:                  # the sensor in the robot frame (t_S^R in m, angles in deg); identity = same frame
  x: 0.0
  y: 0.0
  z: 0.0
  roll_deg: 0.0
  pitch_deg: 0.0
  yaw_deg: 0.0
pose_max_age: 0.2             # s: a scan without a pose uses the buffered poses within this of its stamp
