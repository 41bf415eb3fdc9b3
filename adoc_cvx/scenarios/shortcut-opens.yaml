# An obstacle vanishes and opens a shorter route (a world that changes, docs/decisions.md).
# Units: lengths km, time h, speed km/h, covariances km^2.
# One wall at x = 4.75-5.25 km; its lower part (y = 0-2.5 km) is a door, closed at the start
# and known to be (in the prior). The only open route is the gap at y = 5.5-8 km. At step 20
# the door vanishes; robots near it see the gap open and the swarm should take the short
# route (compare the same run without the event: mean distance D-bar is lower).

name: shortcut-opens
seed: 0

region: {width: 10.0, height: 8.0}
robots: {count: 60, speed: 5.0}
time: {dt: 0.01, max_steps: 700}

initial:
  weights: [0.5, 0.5]
  means: [[3.5, 1.5], [3.5, 3.0]]
  covariances:
    - [[0.15, 0.0], [0.0, 0.15]]
    - [[0.15, 0.0], [0.0, 0.15]]

goal:
  weights: [0.5, 0.5]
  means: [[8.5, 1.5], [8.5, 3.0]]
  covariances:
    - [[0.15, 0.0], [0.0, 0.15]]
    - [[0.15, 0.0], [0.0, 0.15]]

obstacles:
  truth:
    - rect: [4.75, 2.5, 5.25, 5.5]
    - rect: [4.75, 0.0, 5.25, 2.5]   # the door, closed at the start
  prior:
    - rect: [4.75, 2.5, 5.25, 5.5]
    - rect: [4.75, 0.0, 5.25, 2.5]
  events:
    - step: 20
      remove:
        - rect: [4.75, 0.0, 5.25, 2.5]   # the door opens

sensor: {radius: 1.0, occlusion: false}
mapping: {kind: hilbert, resolution: 0.1, options: {}}

planner:
  method: adoc
  collocation: {spacing: 1.0, covariance: [[0.3, 0.0], [0.0, 0.3]]}
  d_th: 2.5
  D: 0.05
  prune: 1.0e-3
  solver: CLARABEL

output: {dir: runs/shortcut-opens, figures: true, animation: false}
