# The paper's simulation scenario (Section VIII, Figs. 1-3).
# Units: lengths km, time h, speed km/h, covariances km^2.
# Equation numbers refer to the ADOC paper. Obstacle coordinates are not given numerically
# in the paper; they are read off Fig. 1 (c)-(d) (two walls with gaps, round obstacles, and
# a passage in the upper right that is blocked but not known to be).

name: paper
seed: 0

# Region of interest W = [0, W] x [0, H], W = 20 km, H = 16 km.
region: {width: 20.0, height: 16.0}

# N = 500 robots with single-integrator dynamics (61), ||u_i|| = 5 km/h, bodies of radius
# 10 m (beyond the paper: no two robots ever closer than 20 m, see docs/decisions.md).
robots: {count: 500, speed: 5.0, radius: 0.01}

# Delta t = 0.01 h; at most T_f = 2000 steps.
time: {dt: 0.01, max_steps: 2000}

# Initial PDF wp_0, Q = 4 components (Fig. 1 a).
initial:
  weights: [0.25, 0.25, 0.25, 0.25]
  means: [[2.0, 3.0], [2.0, 6.5], [2.0, 10.0], [2.0, 13.0]]
  covariances:
    - [[0.4, 0.0], [0.0, 0.6]]
    - [[0.4, 0.0], [0.0, 0.6]]
    - [[0.4, 0.0], [0.0, 0.6]]
    - [[0.4, 0.0], [0.0, 0.6]]

# Goal PDF wp_f, L = 3 components (Fig. 1 b).
goal:
  weights: [0.3, 0.4, 0.3]
  means: [[18.0, 3.5], [18.0, 8.0], [18.0, 12.5]]
  covariances:
    - [[0.4, 0.0], [0.0, 0.4]]
    - [[0.5, 0.15], [0.15, 0.35]]
    - [[0.4, 0.0], [0.0, 0.4]]

obstacles:
  # The actual obstacle region (Fig. 1 d), discovered in situ by the robots.
  truth:
    # wall 1 at x = 7-8 km: gaps at y = 2.5-5 and y = 11-13.5
    - rect: [7.0, 0.0, 8.0, 2.5]
    - rect: [7.0, 5.0, 8.0, 11.0]
    - rect: [7.0, 13.5, 8.0, 16.0]
    # wall 2 at x = 12.5-13.5 km: a single gap at y = 4-6.5
    - rect: [12.5, 0.0, 13.5, 4.0]
    - rect: [12.5, 6.5, 13.5, 10.0]
    - rect: [12.5, 10.0, 13.5, 14.0]   # blocks the upper-right passage (unknown at t_0)
    - rect: [12.5, 14.0, 13.5, 16.0]
    # round obstacles, none of them in the prior map
    - circle: [10.0, 8.0, 0.8]
    - circle: [4.5, 8.0, 0.6]
    - circle: [15.5, 12.0, 0.7]
    - circle: [10.5, 2.0, 0.5]
  # The initial obstacle map m_0 (Fig. 1 c): what the robots believe at t_0.
  prior:
    - rect: [7.0, 0.0, 8.0, 2.5]
    - rect: [7.0, 5.0, 8.0, 11.0]
    - rect: [7.0, 13.5, 8.0, 16.0]
    - rect: [12.5, 0.0, 13.5, 4.0]
    - rect: [12.5, 6.5, 13.5, 10.0]
    # [12.5, 10, 13.5, 14] missing: the passage at y = 10-14 looks open
    - rect: [12.5, 14.0, 13.5, 16.0]
    - rect: [15.5, 5.5, 16.5, 7.0]     # spurious: believed, but not there

# Onboard range sensor with a field of view of radius r = 1 km.
sensor: {radius: 1.0, occlusion: false}

# Occupancy map m_k learned online, on a 0.05 km grid (400 x 320 cells).
mapping: {kind: hilbert, resolution: 0.05, options: {}}

planner:
  method: adoc            # adoc | pdf-apf | sapf | spp (Section VIII-A)
  # Collocation components (62): means at (xi - 0.5, zeta - 0.5) km, xi = 1..20,
  # zeta = 1..16 (K = 320), covariance 0.5 I km^2.
  collocation:
    spacing: 1.0
    covariance: [[0.5, 0.0], [0.0, 0.5]]
  d_th: 4.0               # component distance threshold d_th (45)-(47), km
  D: 0.05                 # PDF step length D (52), km: PDF speed D / dt = 5 km/h
  prune: 1.0e-3           # drop planned components lighter than this
  solver: CLARABEL        # CVXPY solver of the transport LP (48), or "emd"
  solver_options: {}
  feedback: planned       # interpolate from the planned (planned) or estimated (measured) PDF
  goal_edge_rule: interpolated   # edge costs into G_f (after 52): interpolated | paper
  replan_on_map_change: true
  shortest_path_backend: scipy
  # T_k (52): half the moving mass moves at most D per step, no component more than 1.5 D
  # (the paper's WG rule is pace: wg; see docs/decisions.md)
  pace: mass_quantile
  pace_quantile: 0.5
  pace_max_speedup: 1.5

# Artificial potential field (53)-(57).
control:
  gamma: 1.0              # gamma in (53); the paper uses 0.85, see docs/decisions.md (gamma)
  rho_obstacle: 0.3       # varrho: obstacle region of influence, km
  rho_robot: 0.1          # varphi: robot-robot region of influence (54), km

# success: the default rule (98 % of the robots within the 99 % ellipse, chi^2_2 = 9.2103,
# of a goal component, each component's share within 0.02 of its weight; docs/decisions.md).

output: {dir: runs/paper, figures: true, animation: false}
