# Training that keeps modes apart (docs/multimodality.md, "Alternative futures at junctions"). Needs the dataset's
# alternative futures: `tridentnet dataset alternatives --data DATA --world WORLD` writes them.
# - Half the training samples see the route hidden (the roads-only plan raster), and their MSE is left out: the
#   prior cannot know which exit a hidden-route drive took.
# - The paths into every junction's other legal exits are extra best-of-K targets, so some mode learns each exit.
# - Where the route is hidden, the prior gives each of those modes at least 0.15. Exits the data already takes
#   that often are left to the data, so split rates stay calibrated.
# - The off-road term (weight 30) acts on the modes the prior gives mass to.
# Measured on the fork world, the campus and the campus with 3.5x the drives (docs/multimodality.md). The previous
# modes config (logit bound 5, WTA 1, free bits 0, MSE on the posterior's mode, 16 epochs) is documented there.
data:
  route_dropout_p: 0.5
  alternatives: true
loss:
  mse_route_hidden: false
  alt_wta_weight: 1.0
  alt_prior_weight: 1.0
  alt_prior_floor: 0.15
  offroad_weight: 30.0
  offroad_weighting: prior
