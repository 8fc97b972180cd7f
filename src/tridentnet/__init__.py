"""tridentnet: map-free trajectory generation (TridentNet, Paz et al. 2021) on OSM global plans and
semantic local scenes."""

__version__ = "0.1.0"
