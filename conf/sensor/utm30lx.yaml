# Hokuyo UTM-30LX as used in the paper: 270 deg at 0.25 deg, 1081 beams, 30 m limited to 10 m.
name: hokuyo_utm30lx
angle_min_deg: -135.0
angle_increment_deg: 0.25
n_beams: 1081
range_min: 0.1
range_max: 10.0
rate_hz: 20.0
