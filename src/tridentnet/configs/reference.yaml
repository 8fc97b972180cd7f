# The sizes of the authors' later public code (reference.md §2): both encoders read 200 x 200
# inputs (semantic crop area-averaged 2 x 2, the plan at full size), conv 7/5/3/3 -> FC 7,744 -> 1,024,
# fusion 2,048 -> 256 -> 128; lr 9e-4, constant, 40 epochs, the reference loss (KL weight 1 from the
# start, no free bits or MI term, per-step log-likelihood clamped at 6). Positions stay cumulative
# deltas: the reference's absolute outputs (model.position_mode=absolute) stall with this decoder
# (measured: val ADE 7.8 m after 5 epochs vs 0.37 m for deltas). About 4x slower to train than the default.
model:
  semantic_input_px: 200
  plan_input_px: 200
  drop_background: false
  image_feature_dim: 1024
  fusion_hidden: 256
  map_code_dim: 128
  position_mode: delta
loss:
  kl_weight: 1.0
  kl_anneal_steps: 0
  free_bits: 0.0
  mi_weight: 0.0
  loglik_max: 6.0
train:
  epochs: 40
  lr: 0.0009
  weight_decay: 0.0
  schedule: constant
  grad_clip_norm: null
