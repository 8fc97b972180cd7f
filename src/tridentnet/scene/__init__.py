"""The local scene: semantic classes and maps, ego-centric crops, probabilistic mapping."""
