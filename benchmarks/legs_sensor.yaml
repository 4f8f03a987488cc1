# A net trained for the leg recordings' own LIDAR against the UTM-30LX net resampled onto it
# (benchmarks/legs_sensor.py): the same recipe (the laptop profile) and the same budget in scans seen.
net: vgg
max_samples: 100000       # scans seen by each net
sensors:
  utm30lx: {data: data/synthetic}                 # the pipeline's dataset (`dvc repro generate`)
  leg_tracker: {n_scans: 400000}                  # generated here, conf/sensor/leg_tracker.yaml
