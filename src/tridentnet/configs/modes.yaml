# Training that keeps modes apart (docs/multimodality.md): half the training samples with the route hidden,
# the MSE on the posterior's mode (the prior's z* would be pulled between the exits), Trajectron++'s mutual
# information on both the prior and the posterior, and a best-of-K (winner-takes-all) term. Measured on the
# fork world only; the campus default (default.yaml) is unchanged until it is measured there.
data:
  route_dropout_p: 0.5
loss:
  mse_mode: posterior
  mi_on: both
  mi_weight: 1.0
  wta_weight: 1.0
