# A smoke run: two short epochs on a few samples (checks a dataset and the pipeline end to end).
data:
  max_train_samples: 512
  max_val_samples: 128
train:
  epochs: 2
log:
  tensorboard: false
