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
# --- numbers that are faults, not readings: refused (counted) before they reach the filter ---
max_abs_stamp: 1.0e+10        # s: a larger stamp is a bad_stamp (nanoseconds taken for seconds; the filter's dt^3)
max_abs_position: 1.0e+6      # m: a robot position beyond this is a bad_pose
max_valid_range: 1000.0       # m: a finite range above this is the sensor failing, like 0 or negative ranges
# --- the scan clock (runtime/clock.py) ---
clock_max_forward_jump: 60.0  # s: a stamp further ahead of the last scan is refused as a glitch ...
clock_confirm_scans: 5        # ... unless this many consecutive scans agree on it: then the map restarts there
clock_max_backward_jump: 1.0  # s: a scan at most this far behind the last is out of order (skipped as stale)
clock_backward: reset         # further back: reset (time jumped back, a looped bag: the map restarts) | refuse
resampler_cache: 8            # scan geometries other than the model's whose resampling is kept (least recent goes)
