# Wipe a whiteboard in a zig-zag, starting at the upper-left corner (thesis §6.3, figs 6.14-6.17).
# Board size enters through its four corners, as in the thesis (§5.2.1: "four constraints;
# corners vs. end-effector"): one relation per corner, each in the board's own frame (x to the
# right, y downwards, z into the board). Where the demonstrations' boards differed in size, a
# corner's offset varies with the distance from that corner, so its variance grows there; the
# product of the four Gaussians then leans on the nearest corners and the zig-zag stretches
# with a new board (docs/tutorial.md, "Whiteboard: how size generalises").
# The corners are the demonstrator's `board` frame moved by its size (dbnimit.pipeline adds
# them when a demonstration lacks them).
name: whiteboard
robot: zora
objects: [corner_ul, corner_ur, corner_lr, corner_ll]
relations:
  - {object: corner_ul, reference: initial, frame: object, dims: position}
  - {object: corner_ur, reference: initial, frame: object, dims: position}
  - {object: corner_lr, reference: initial, frame: object, dims: position}
  - {object: corner_ll, reference: initial, frame: object, dims: position}
joint_constraints: off
alignment:
  method: ddtw               # derivatives: strokes pair up whatever the board's position (no
                             # alignment: coverage 0.56-0.68 with 4 time-warped demonstrations)
  signals: [effector]
  band: 0.2
kernel:
  bandwidth: 0.01            # strokes are short in normalised time
  variance_floor:
    position: 1.0e-6
reproduction:
  method: batch
  steps: 150
  obstacles: {margin: 0.01, sigma: 0.001, alpha: 100.0}   # sigma as tight as the 1 mm task floor: the patch wins
