# Handwritten letters (2-D, pbdlib letters data): the start and end points as constant frames.
name: letters
robot: point
dim: 2
objects: [start, end]
relations:
  - {object: start, reference: initial}
  - {object: end, reference: initial}
alignment: {method: none}
kernel:
  bandwidth: 0.01
  variance_floor: {position: 1.0e-4}
reproduction: {method: fusion, steps: 200}
