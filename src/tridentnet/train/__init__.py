"""Training: typed configuration, the loop, checkpoints, DistributedDataParallel, torch datasets."""
