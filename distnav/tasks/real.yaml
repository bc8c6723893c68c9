# The real-robot experiment (paper Sec. V-C, Fig. 13): two local regions, A and B, a lab room and
# the corridor outside it; the robot steps 1 m and turns 90°.
#
#   y
#   6 +-----------+
#     |     A     |
# 4.6 |           +--------------------------------+
#     |           d   B (corridor, 12 m x 2.2 m)    |
# 2.4 |           +--------------------------------+
#   0 +-----------+
#     x: 0 .. 7 (A), 7 .. 19 (B)
#
# The lattice has its origin at the start and spacing 1 m; the door centre and the goal lie on it.
name: real
scene:
  layout:
    seed: 5
    wall_height: 2.8
    wall_thickness: 0.12
    door_height: 2.1
    spaces:
      - {name: A, kind: room, box: [0, 0, 7, 6], palette: lab_white, furniture: sparse, decor: some}
      - {name: B, kind: corridor, box: [7, 2.4, 19, 4.6], palette: corridor_grey, furniture: sparse, decor: some}
    doors:
      - {between: [A, B], at: 3.5, width: 1.2}
agent: {radius: 0.2, height: 1.4, step: 1.0, turn_deg: 90, camera_height: 1.2, fov_deg: 60, resolution: 256}
regions:
  - {name: A, box: [0, 0, 7, 6]}
  - {name: B, box: [7, 2.4, 19, 4.6]}
start: [1.5, 1.5, 0]      # in the lab, facing +x
goal: [17.5, 3.5, 0]      # near the far end of the corridor: start + (16, 2) steps of 1 m
