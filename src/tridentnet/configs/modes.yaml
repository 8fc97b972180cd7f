# Training that keeps modes apart (docs/multimodality.md): half the training samples with the route hidden,
# the MSE on the posterior's mode (the prior's z* would be pulled between the exits), Trajectron++'s mutual
# information on the posterior only (on the prior it sharpens each sample's p(z|m) against a 50/50 split), a
# best-of-K (winner-takes-all) term, and no free-bits floor (below the floor the prior gets no gradient at all,
# and the few junction samples with the route hidden are where it must learn the split rates). The logit bound
# is 5 (2.5 elsewhere) and training runs 16 epochs: on the fork world (world version 2) both met more of the
# issue's goals than 2.5 and 8 epochs, over 2–3 seeds each (docs/multimodality.md, "The logit bound").
# Measured on the fork world only; the campus default (default.yaml) is unchanged until it is measured there.
model:
  logit_bound: 5.0
data:
  route_dropout_p: 0.5
loss:
  mse_mode: posterior
  mi_on: posterior
  mi_weight: 1.0
  wta_weight: 1.0
  free_bits: 0.0
train:
  epochs: 16
