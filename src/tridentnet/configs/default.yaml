# The default TridentNet run (the values of the built-in defaults, spelled out).
# Fast CPU model: both image encoders read 100 x 100 class fractions (the 400 x 400 semantic crop
# area-averaged 4 x 4, the 200 x 200 plan 2 x 2); ~300 training samples/s at batch 32 on 2 cores in
# float32, 350-520 with the image encoders in bfloat16 (train.amp) on a CPU with AMX.
model:
  semantic_input_px: 100
  plan_encoder: raster
  plan_input_px: 100
  image_feature_dim: 256
  num_modes: 12
  position_mode: delta
loss:
  kl_weight: 1.0
  kl_anneal_steps: 200
  free_bits: 0.07
  mi_weight: 1.0
  mse_weight: 1.0
train:
  epochs: 10
  batch_size: 32
  lr: 0.002
  schedule: onecycle
  warmup_fraction: 0.1
  amp: true  # the image encoders in bfloat16 where the device computes it natively (CUDA, AVX-512 BF16 or AMX)
