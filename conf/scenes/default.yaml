# Multi-object scenes for a detector that reads the whole scan: ellipses from the `data` group's
# distribution, some touching, among walls and boxes (src/ellipsemap/data/scenes.py).
n_scenes: 150000        # all splits together
split:                  # fractions of n_scenes, summing to 1
  train: 0.8
  val: 0.1
  test: 0.1
shard_size: 10000       # scenes per shard file
n_min: 0                # ellipses per scene ~ U{n_min..n_max}; n_max is also the number of label slots
n_max: 12
p_touch: 0.4            # probability that a body is placed next to an ellipse already placed
gap_min: 0.005          # gap between a touching body and its neighbour ~ U[gap_min, gap_max] (m)
gap_max: 0.10
p_wall: 0.5             # probability that a scene has walls, then 1..max_walls of them
max_walls: 3
wall_length: [1.0, 8.0] # wall length ~ U[min, max] (m)
max_boxes: 4            # boxes per scene ~ U{0..max_boxes}
box_side: [0.1, 1.0]    # each side of a box ~ U[min, max] (m)
max_attempts: 50        # draws of one body before its scene goes without it
touching: 0.05          # gap below which the card counts a pair as touching (m)
