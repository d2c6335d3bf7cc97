name: floorplan
description: example image suite; a 512x384 px floor plan (gray = unknown) at 8x8 px per cell
seed: 0
count: 100
map:
  source: images
  files: [floorplan.png]      # relative to this file; a folder takes every image in it
  occupied_thresh: 0.65       # occupancy p = (255 - pixel) / 255 above this: blocked
  free_thresh: 0.196          # below this: free (or one `threshold: 0.5` for both)
  negate: false
  unknown: blocked            # pixels between the thresholds, and transparent ones
  downsample: 8               # a cell is 8x8 px, blocked when any of its pixels is
scenario:
  min_distance: 20
budget:
  time_s: 1.0
