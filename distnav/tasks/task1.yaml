# Task 1 (paper Sec. V-B, Fig. 9 left): from a cluttered office, through a corridor, into another
# cluttered office. Three local regions: start_room, corridor, goal_room.
#
#   y
#  14 +------------+-------------+
#     |            | goal_room   |
#   8 +------------+--door-------+     corridor 14 m x 2 m
#     |        corridor          |
#   6 +---door-----+-------------+
#     | start_room |
#   0 +------------+  x: 0 .. 6 (start_room), 8 .. 14 (goal_room)
#
# The lattice has its origin at the start and spacing agent.step (0.4 m); the door centres and the
# goal lie on it (start + whole steps), so the route through each door is centred on lattice points.
name: task1
scene:
  layout:
    seed: 11
    wall_height: 3.0
    wall_thickness: 0.1
    door_height: 2.1
    spaces:
      - {name: start_room, kind: room, box: [0, 0, 6, 6], palette: office_sand, furniture: dense, decor: many}
      - {name: corridor, kind: corridor, box: [0, 6, 14, 8], palette: corridor_grey, furniture: sparse, decor: many}
      - {name: goal_room, kind: room, box: [8, 8, 14, 14], palette: office_blue, furniture: dense, decor: many}
    doors:
      - {between: [start_room, corridor], at: 4.6, width: 1.0}
      - {between: [corridor, goal_room], at: 9.4, width: 1.0}
agent: {radius: 0.2, height: 1.4, step: 0.4, turn_deg: 90, camera_height: 1.2, fov_deg: 60, resolution: 256}
regions:
  - {name: start_room, box: [0, 0, 6, 6]}
  - {name: corridor, box: [0, 6, 14, 8]}
  - {name: goal_room, box: [8, 8, 14, 14]}
start: [1.4, 1.4, 0]      # deep in the start room's far corner, facing +x
goal: [12.6, 12.6, 90]    # deep in the goal room: start + (28, 28) steps of 0.4 m
