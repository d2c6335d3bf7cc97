name: rooms_32x32
description: 32x32 rooms of 7x7 cells, one door per wall
seed: 0
count: 300
map:
  generator: rooms
  size: 32
  room_size: 7
  doors: 1
scenario:
  min_distance: 10
budget:
  time_s: 1.0
