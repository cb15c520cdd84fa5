# Two nav2 example maps stacked as a two-level building (see README.md beside this file).
# The lift stop and the places were chosen from the grids' distance transforms: each point is free
# with at least 2 m to the nearest non-free cell of its map (the lift: 3.5 m on the depot, 3.9 m
# on the warehouse, at the same x, y in both frames), and places are more than 10 m apart.
format: ros-maps/1
name: depot-warehouse
description: nav2's depot map as level 1 and its warehouse map as level 2, joined by one lift.
levels:
  - {level: 1, name: depot, map: depot.yaml, elevation_m: 0.0}
  - {level: 2, name: warehouse, map: warehouse.yaml, elevation_m: 4.0}
connectors:
  - id: lift-1
    kind: lift
    stops:
      - {level: 1, x: 3.8, y: 3.9}
      - {level: 2, x: 3.8, y: 3.9}
places:
  - {name: depot-dock, level: 1, x: 14.7, y: 9.0}
  - {name: depot-east, level: 1, x: 27.7, y: 8.7}
  - {name: warehouse-aisle-a, level: 2, x: -5.5, y: -13.0}
  - {name: warehouse-far, level: 2, x: 11.1, y: 21.2}
