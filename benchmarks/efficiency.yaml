# The efficiency benchmark (issue: oracle-relative metrics over many kinds of scenario):
# adoc-cvx sweep benchmarks/efficiency.yaml --out runs/efficiency && adoc-cvx report runs/efficiency
# Results of this release (seed 0, 2 local workers): docs/benchmarks/efficiency/.
scenarios: [paper, narrow, clutter, crossing, prior-open, prior-closed, serpentine, door-closes, shortcut-opens, enclosed-goal]
methods: [adoc, pdf-apf, sapf, spp]
seeds: [0]
set:
  output.figures: [false]
