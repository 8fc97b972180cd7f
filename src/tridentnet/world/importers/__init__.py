"""Real worlds: importers that turn Argoverse 2 logs and Lanelet2 maps into tridentnet world folders.

- :mod:`~tridentnet.world.importers.av2` — AV2 sensor logs / motion-forecasting scenarios;
- :mod:`~tridentnet.world.importers.lanelet2` — Lanelet2 OSM XML maps, drives generated along lanelets;
- :mod:`~tridentnet.world.importers.osm_export` — the OSM road graph written from lane centre lines;
- :mod:`~tridentnet.world.importers.raster` — vector map → class-id raster;
- :mod:`~tridentnet.world.importers.cli` — ``tridentnet world import``.
"""
