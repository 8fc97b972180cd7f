# Training for closed-loop driving (docs/closed-loop.md): the default config plus the off-road loss term (weight
# 30, the planned footprints' distance off the crop's road) and manoeuvre-balanced sampling (α 0.5). Use it with
# recovery samples (`tridentnet dataset build --perturb 0.5`) and drive with `tridentnet_refined`: on the campus's
# 7 test drives this gave DAC 7 / 7 in two training seeds (z* alone 4 / 7), at an open-loop ADE_FULL of
# 0.34-0.35 m against 0.32 m for the demo's configuration (balance only).
data:
  manoeuvre_balance: 0.5
loss:
  offroad_weight: 30.0
