# Task 2 with its 9 m x 8 m goal hall cut in two (issue #16): under the sparse reward the hall's head
# rarely finds the goal corner from a random start; a half hall is a smaller search, and the entry
# half's target is the whole 8 m line to the far half, not one corner.
#   python -m experiments.reproduce --tasks 2 --profiles sparse --methods regional \
#       --regions experiments/regions/task2-split-hall.yaml --variant split-hall
regions:
  - {name: start_hall, box: [0, 4, 9, 12]}
  - {name: corridor, box: [9, 5.1, 27, 7.3]}
  - {name: goal_hall_entry, box: [27, 0, 31.6, 8]}
  - {name: goal_hall_far, box: [31.6, 0, 36, 8]}
