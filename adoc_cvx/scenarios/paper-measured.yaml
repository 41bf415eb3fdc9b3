# the paper scenario, re-planned from the robots' measured PDF
# The built-in scenario 'paper' with planner.feedback: measured; regenerate with
# adoc_cvx.scenarios.builtin_variant_yaml(name).
name: paper-measured
seed: 0
region: {width: 20.0, height: 16.0}
robots: {count: 500, speed: 5.0, radius: 0.01}
time: {dt: 0.01, max_steps: 2000}
initial:
  weights: [0.25, 0.25, 0.25, 0.25]
  means:
  - [2.0, 3.0]
  - [2.0, 6.5]
  - [2.0, 10.0]
  - [2.0, 13.0]
  covariances:
  - - [0.4, 0.0]
    - [0.0, 0.6]
  - - [0.4, 0.0]
    - [0.0, 0.6]
  - - [0.4, 0.0]
    - [0.0, 0.6]
  - - [0.4, 0.0]
    - [0.0, 0.6]
goal:
  weights: [0.3, 0.4, 0.3]
  means:
  - [18.0, 3.5]
  - [18.0, 8.0]
  - [18.0, 12.5]
  covariances:
  - - [0.4, 0.0]
    - [0.0, 0.4]
  - - [0.5, 0.15]
    - [0.15, 0.35]
  - - [0.4, 0.0]
    - [0.0, 0.4]
obstacles:
  truth:
  - rect: [7.0, 0.0, 8.0, 2.5]
  - rect: [7.0, 5.0, 8.0, 11.0]
  - rect: [7.0, 13.5, 8.0, 16.0]
  - rect: [12.5, 0.0, 13.5, 4.0]
  - rect: [12.5, 6.5, 13.5, 10.0]
  - rect: [12.5, 10.0, 13.5, 14.0]
  - rect: [12.5, 14.0, 13.5, 16.0]
  - circle: [10.0, 8.0, 0.8]
  - circle: [4.5, 8.0, 0.6]
  - circle: [15.5, 12.0, 0.7]
  - circle: [10.5, 2.0, 0.5]
  prior:
  - rect: [7.0, 0.0, 8.0, 2.5]
  - rect: [7.0, 5.0, 8.0, 11.0]
  - rect: [7.0, 13.5, 8.0, 16.0]
  - rect: [12.5, 0.0, 13.5, 4.0]
  - rect: [12.5, 6.5, 13.5, 10.0]
  - rect: [12.5, 14.0, 13.5, 16.0]
  - rect: [15.5, 5.5, 16.5, 7.0]
  events: []
sensor: {radius: 1.0, occlusion: false}
mapping:
  kind: hilbert
  resolution: 0.05
  options: {feature_spacing: 0.25, length_scale: 0.25, cutoff: 3.0, prior_logit: 2.0,
    prior_confidence: 1.0, regularization: 0.5, newton_iterations: 8, newton_tol: 5.0,
    hessian_stride: 2, max_block: 24, max_rounds: 3}
planner:
  method: adoc
  collocation:
    spacing: 1.0
    covariance:
    - [0.5, 0.0]
    - [0.0, 0.5]
  d_th: 4.0
  D: 0.05
  prune: 0.001
  solver: CLARABEL
  solver_options: {}
  feedback: measured
  goal_edge_rule: interpolated
  replan_on_map_change: true
  shortest_path_backend: scipy
  pace: mass_quantile
  pace_quantile: 0.5
  pace_max_speedup: 1.5
  fallback_solvers: []
  obstacle_mass_bound: 0.05
  restart_after_steps: 50
  feedback_tolerance: 0.5
  path_cost: w2
  tie_break: 0.05
  obstacle_weight: null
  scout_fraction: 0.01
  spp_resolution: 0.25
  assignment_exact_max: 4000
control: {law: transport, reassign_every: 1, switching_cost: 0.5, path_grid: 0.25,
  target_quantile: 0.9, separation: 1.0, delay_levels: 0.5, delay_trigger: 0.45, field_reuse: true,
  gamma: 1.0, rho_obstacle: 0.3, rho_robot: 0.1, w1: 30.0, w2: 1.0, kde_bandwidth: 0.25,
  density_resolution: 0.1, target_capture_radius: 0.1, max_backtracks: 20, rho_floor: 0.001,
  far_field_fraction: 0.05, far_field_bandwidth: 1.0, surplus_tolerance: 0.01, far_field_grid: 0.25,
  clearance_cells: 1}
success: {fraction: 0.98, mahalanobis2: 9.2103, weight_tolerance: 0.02}
output: {dir: runs/paper-measured, figures: true, animation: false}
