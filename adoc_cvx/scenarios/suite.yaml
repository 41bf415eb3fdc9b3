# The built-in suite: the paper scenario, the shipped efficiency scenarios and fresh family
# draws, every method, seeds 0-4 (340 cells; the time on 2 cores is in the README). Run it
# with `adoc-cvx sweep suite --out DIR`, then `adoc-cvx report DIR`. Cells whose scenario cannot be solved end `unreachable`, which the
# report counts (enclosed-goal is one on purpose).
scenarios:
  - paper
  - narrow
  - clutter
  - goals
  - prior-open
  - prior-closed
  - serpentine
  - crossing
  - crowd
  - door-closes
  - shortcut-opens
  - enclosed-goal
  - {family: walls, seeds: [0]}
  - {family: clutter, seeds: [0]}
  - {family: maze, seeds: [0]}
  - {family: narrow, seeds: [0]}
  - {family: goals, seeds: [0]}
methods: [adoc, pdf-apf, sapf, spp]
seeds: [0, 1, 2, 3, 4]
set:
  output.figures: [false]
