# A small scenario for tests and demos: runs in seconds.
# Units: lengths km, time h, speed km/h, covariances km^2.
# One wall at x = 3.75-4.25 km (between two columns of collocation means) with a 3 km gap
# at y = 1.5-4.5 km, a round obstacle behind the gap that the robots discover, and a coarse
# 0.1 km map grid. The collocation components are narrower than the paper's (0.3 I instead
# of 0.5 I km^2) so that one crossing the gap at y = 2.5 or 3.5 km has under 0.02 of its
# mass on the wall (0.04 with 0.5 I).

name: small
seed: 0

region: {width: 8.0, height: 6.0}
robots: {count: 60, speed: 5.0}
time: {dt: 0.01, max_steps: 400}

initial:
  weights: [0.5, 0.5]
  means: [[1.2, 2.0], [1.2, 4.0]]
  covariances:
    - [[0.15, 0.0], [0.0, 0.2]]
    - [[0.15, 0.0], [0.0, 0.2]]

goal:
  weights: [0.6, 0.4]
  means: [[6.8, 1.8], [6.8, 4.2]]
  covariances:
    - [[0.15, 0.0], [0.0, 0.15]]
    - [[0.2, 0.05], [0.05, 0.15]]

obstacles:
  truth:
    - rect: [3.75, 0.0, 4.25, 1.5]
    - rect: [3.75, 4.5, 4.25, 6.0]
    - circle: [5.6, 3.0, 0.4]        # not in the prior map
  prior:
    - rect: [3.75, 0.0, 4.25, 1.5]
    - rect: [3.75, 4.5, 4.25, 6.0]

sensor: {radius: 1.0, occlusion: false}
mapping: {kind: hilbert, resolution: 0.1, options: {}}

planner:
  method: adoc
  collocation: {spacing: 1.0, covariance: [[0.3, 0.0], [0.0, 0.3]]}   # K = 48, eq. (62)
  d_th: 2.5
  D: 0.05
  prune: 1.0e-3
  solver: CLARABEL

output: {dir: runs/small, figures: true, animation: false}
