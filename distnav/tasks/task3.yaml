# Task 3: an office floor the size of an S3DIS area (the large building of issue #12). Twelve local
# regions: eight cluttered offices of different sizes and palettes, a west corridor with offices on
# both sides, an open-plan lobby, and an L-shaped corridor (north leg, then east leg, joined by an
# opening without a door frame) with offices along it. The route from the start (deep in the
# south-west office) to the goal (deep in the far east office) crosses six regions:
# office_sw → corridor_west → lobby → corridor_north → corridor_east → office_goal.
# The other six offices lie off the route; they are part of the task and trained too.
#
# The plan (metres; `distnav scene info --task 3 --map map.png` draws it):
#   south row, y 0 .. 7.8      office_sw (the start) x 0 .. 7, office_s2 7 .. 14, office_s3 14 .. 22
#   corridor_west              x 0 .. 22, y 7.8 .. 10.2: a door into each of the five offices beside it
#   north row, y 10.2 .. 17    office_n1 x 0 .. 10, office_n2 10 .. 22
#   lobby (open-plan hall)     x 22 .. 31.8, y 0 .. 12.4: doors to corridor_west and corridor_north
#   corridor_north             x 29.4 .. 31.8, y 12.4 .. 26.2; office_w (x 22 .. 29.4, y 12.4 .. 19.4) off it
#   corridor_east              x 31.8 .. 50, y 23.8 .. 26.2, open to corridor_north's top end (the L's turn)
#   east row, y 14 .. 23.8     office_e x 31.8 .. 41, office_goal (the goal) 41 .. 50: doors into corridor_east
#
# The lattice has its origin at the start and spacing agent.step (0.4 m); every door centre and the
# goal lie on it (start + whole steps), so the route through each door is centred on lattice points.
name: task3
scene:
  layout:
    seed: 31
    wall_height: 3.0
    wall_thickness: 0.1
    door_height: 2.1
    palettes:
      - {name: office_rose, wall: [232, 206, 204], floor: [118, 84, 80], floor_alt: [98, 68, 66], floor_pattern: planks,
         tile: 0.25, trim: [96, 60, 58], accent: [176, 52, 84], wood: [196, 170, 140], metal: [80, 74, 74]}
      - {name: office_ochre, wall: [236, 220, 160], floor: [92, 86, 70], floor_alt: [120, 112, 92], floor_pattern: checker,
         tile: 0.6, trim: [110, 90, 40], accent: [60, 60, 140], wood: [140, 96, 60], metal: [60, 58, 54]}
      - {name: office_lilac, wall: [208, 200, 228], floor: [170, 170, 180], floor_alt: [132, 130, 150], floor_pattern: stripes,
         tile: 0.4, trim: [80, 70, 110], accent: [220, 120, 40], wood: [176, 140, 110], metal: [90, 92, 100]}
      - {name: office_mint, wall: [196, 232, 220], floor: [84, 110, 100], floor_alt: [70, 92, 84], floor_pattern: plain,
         tile: 0.5, trim: [40, 90, 80], accent: [200, 60, 40], wood: [210, 190, 150], metal: [56, 66, 64]}
    spaces:
      - {name: office_sw, kind: room, box: [0, 0, 7, 7.8], palette: office_sand, furniture: dense, decor: many}
      - {name: office_s2, kind: room, box: [7, 0, 14, 7.8], palette: office_green, furniture: dense, decor: many}
      - {name: office_s3, kind: room, box: [14, 0, 22, 7.8], palette: lab_white, furniture: dense, decor: some}
      - {name: corridor_west, kind: corridor, box: [0, 7.8, 22, 10.2], palette: corridor_grey, furniture: sparse, decor: many}
      - {name: office_n1, kind: room, box: [0, 10.2, 10, 17], palette: office_blue, furniture: dense, decor: many}
      - {name: office_n2, kind: room, box: [10, 10.2, 22, 17], palette: office_rose, furniture: dense, decor: some}
      - {name: lobby, kind: hall, box: [22, 0, 31.8, 12.4], palette: hall_stone, furniture: sparse, decor: some}
      - {name: corridor_north, kind: corridor, box: [29.4, 12.4, 31.8, 26.2], palette: corridor_teal, furniture: sparse, decor: many}
      - {name: office_w, kind: room, box: [22, 12.4, 29.4, 19.4], palette: office_ochre, furniture: dense, decor: many}
      - {name: corridor_east, kind: corridor, box: [31.8, 23.8, 50, 26.2], palette: hall_slate, furniture: sparse, decor: many}
      - {name: office_e, kind: room, box: [31.8, 14, 41, 23.8], palette: office_lilac, furniture: dense, decor: many}
      - {name: office_goal, kind: room, box: [41, 14, 50, 23.8], palette: office_mint, furniture: dense, decor: many}
    doors:
      - {between: [office_sw, corridor_west], at: 5.0, width: 1.0}
      - {between: [office_s2, corridor_west], at: 10.6, width: 1.0}
      - {between: [office_s3, corridor_west], at: 18.2, width: 1.0}
      - {between: [office_n1, corridor_west], at: 5.8, width: 1.0}
      - {between: [office_n2, corridor_west], at: 16.6, width: 1.0}
      - {between: [corridor_west, lobby], at: 9.0, width: 1.6}
      - {between: [lobby, corridor_north], at: 30.6, width: 1.6}
      - {between: [office_w, corridor_north], at: 16.2, width: 1.0}
      - {between: [corridor_north, corridor_east], at: 25.0, width: 2.2, kind: opening}
      - {between: [office_e, corridor_east], at: 36.2, width: 1.0}
      - {between: [office_goal, corridor_east], at: 42.6, width: 1.0}
agent: {radius: 0.2, height: 1.4, step: 0.4, turn_deg: 90, camera_height: 1.2, fov_deg: 60, resolution: 256}
regions:
  - {name: office_sw, box: [0, 0, 7, 7.8]}
  - {name: office_s2, box: [7, 0, 14, 7.8]}
  - {name: office_s3, box: [14, 0, 22, 7.8]}
  - {name: corridor_west, box: [0, 7.8, 22, 10.2]}
  - {name: office_n1, box: [0, 10.2, 10, 17]}
  - {name: office_n2, box: [10, 10.2, 22, 17]}
  - {name: lobby, box: [22, 0, 31.8, 12.4]}
  - {name: corridor_north, box: [29.4, 12.4, 31.8, 26.2]}
  - {name: office_w, box: [22, 12.4, 29.4, 19.4]}
  - {name: corridor_east, box: [31.8, 23.8, 50, 26.2]}
  - {name: office_e, box: [31.8, 14, 41, 23.8]}
  - {name: office_goal, box: [41, 14, 50, 23.8]}
start: [1.4, 1.4, 0]      # deep in the south-west office's far corner, facing +x
goal: [48.6, 15.4, -90]   # deep in the goal office's far corner: start + (118, 35) steps of 0.4 m
