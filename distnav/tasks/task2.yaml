# Task 2 (paper Sec. V-B, Fig. 9 right): from one wide hall, along a long corridor, to another
# wide hall; the challenge is the size of the regions and the length of the path. Three local
# regions: start_hall, corridor, goal_hall.
#
#   y
#  12 +-----------+
#     | start_hall|
#   7.3|         d====== corridor 18 m x 2.2 m =======d  goal_hall  |
#   5.1|         |                                    |            |
#   4 +-----------+                                    |            |
#   0                                                  +------------+
#     x: 0 .. 9 (start_hall, y 4 .. 12), 9 .. 27 (corridor), 27 .. 36 (goal_hall, y 0 .. 8)
#
# The lattice has its origin at the start and spacing agent.step (0.4 m); the door centres and the
# goal lie on it (start + whole steps).
name: task2
scene:
  layout:
    seed: 23
    wall_height: 3.0
    wall_thickness: 0.1
    door_height: 2.1
    spaces:
      - {name: start_hall, kind: hall, box: [0, 4, 9, 12], palette: hall_stone, furniture: sparse, decor: some}
      - {name: corridor, kind: corridor, box: [9, 5.1, 27, 7.3], palette: corridor_teal, furniture: sparse, decor: many}
      - {name: goal_hall, kind: hall, box: [27, 0, 36, 8], palette: hall_slate, furniture: sparse, decor: some}
    doors:
      - {between: [start_hall, corridor], at: 6.2, width: 1.6}
      - {between: [corridor, goal_hall], at: 6.2, width: 1.6}
agent: {radius: 0.2, height: 1.4, step: 0.4, turn_deg: 90, camera_height: 1.2, fov_deg: 60, resolution: 256}
regions:
  - {name: start_hall, box: [0, 4, 9, 12]}
  - {name: corridor, box: [9, 5.1, 27, 7.3]}
  - {name: goal_hall, box: [27, 0, 36, 8]}
start: [1.4, 10.6, 0]     # the start hall's far corner, facing +x
goal: [34.6, 1.8, -90]    # the goal hall's far corner: start + (83, -22) steps of 0.4 m
