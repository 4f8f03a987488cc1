# The one-pass detector's grouping of per-beam votes into objects (src/ellipsemap/grouping.py). Its model card
# carries the settings it was trained and scored with (conf/scan_net/default.yaml `grouping`); a key set
# here wins over the card's (exports/scan.json `grouping`), e.g. the values it ships with:
#   threshold: 0.3        # objectness above which a return votes
#   radius: 1.3           # votes within this share of the seed's minor radius are one object
#   min_reach: 0.04       # m: and at least this far
#   min_votes: 3          # an object needs this many votes
#   max_objects: 32       # objects per scan at most
#   occlusion_beams: 1    # a nearer return within this many beams of an object's edge: it may be cut off
