# The scanner of the labelled leg recordings (data/real/labelled/): 768 beams over 270 deg at
# 360/1024 deg, 11 m. `dvc exp run -S sensor=leg_tracker` trains the nets on its own beams.
name: leg_tracker_768
angle_min_deg: -135.0
angle_increment_deg: 0.3515625
n_beams: 768
range_min: 0.03
range_max: 11.0
rate_hz: 7.5
