# What the runtime accepts. Each number's range is declared in runtime/config.py (InputConfig): a value
# outside it stops the load.
geometry_mismatch: resample   # a scan of another LIDAR: resample (by angle onto the model's beams) | refuse
calibration:                  # the sensor in the robot frame (t_S^R in m, within 1000; angles in deg, within
                              # 360); identity = same frame
  x: 0.0
  y: 0.0
  z: 0.0
  roll_deg: 0.0
  pitch_deg: 0.0
  yaw_deg: 0.0
pose_max_age: 0.2             # s: a scan without a pose uses the buffered poses within this of its stamp
# --- numbers that are faults, not readings: refused (counted) before they reach the filter ---
max_abs_stamp: 1.0e+10        # s: a larger stamp is a bad_stamp (nanoseconds taken for seconds; the filter's dt^3:
                              # at most 1e12)
max_abs_position: 1.0e+6      # m: a robot position beyond this is a bad_pose (at most 1e9: a float's resolution)
max_valid_range: 1000.0       # m: a finite range above this is the sensor failing, like 0 or negative ranges
# --- the scan clock (runtime/clock.py) ---
clock_max_step: 0.5           # s: a scan at most this far ahead of the last is taken at once ...
clock_step_periods: 4.0       # ... or this many of the line's scan periods (median step), if longer; one further
                              # ahead, or further back than clock_max_backward_jump, is held off the time line ...
clock_confirm_scans: 5        # ... until this many usable scans agree on a new line (a real jump: the held scans
                              # are then processed); a lone glitch is dropped, the map and ids stay as they were
clock_period_steps: 16        # the line's scan period is the median of its last this many steps
clock_candidate_lines: 4      # pending lines held at once (a new line among interleaved glitches is still confirmed)
clock_max_forward_jump: 60.0  # s: a confirmed line further ahead than this restarts the map (a gap up to it: the map goes on)
clock_max_backward_jump: 1.0  # s: a scan at most this far behind the last is out of order (skipped as stale)
clock_backward: reset         # a confirmed line further back: reset (a looped bag: the map restarts) | refuse (stale)
resampler_cache: 8            # scan geometries other than the model's whose resampling is kept (least recent goes)
