# A door closes on the planned route (a world that changes, docs/decisions.md).
# Units: lengths km, time h, speed km/h, covariances km^2.
# One wall at x = 4.75-5.25 km with two gaps: y = 0-2.5 km (short route) and y = 5.5-8 km
# (long route). At step 50, with the swarm on its way to the lower gap, a door fills that gap:
# the robots sense it, the map changes and the planner must take the upper gap.

name: door-closes
seed: 0

region: {width: 10.0, height: 8.0}
robots: {count: 60, speed: 5.0}
time: {dt: 0.01, max_steps: 700}

initial:
  weights: [0.5, 0.5]
  means: [[1.5, 1.5], [1.5, 3.0]]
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
  prior:
    - rect: [4.75, 2.5, 5.25, 5.5]
  events:
    - step: 50
      add:
        - rect: [4.75, 0.0, 5.25, 2.5]   # the door: the lower gap closes

sensor: {radius: 1.0, occlusion: false}
mapping: {kind: hilbert, resolution: 0.1, options: {}}

planner:
  method: adoc
  collocation: {spacing: 1.0, covariance: [[0.3, 0.0], [0.0, 0.3]]}
  d_th: 2.5
  D: 0.05
  prune: 1.0e-3
  solver: CLARABEL

output: {dir: runs/door-closes, figures: true, animation: false}
