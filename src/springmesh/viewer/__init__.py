"""The live browser viewer (viser) and offscreen frames.

- ``app``: ViewerApp, which puts the pieces together;
- ``config``: ViewerConfig (what "Rebuild" applies) and the parsing of panel values;
- ``panel``: the panel's widgets, the action each asks for, reading them back;
- ``session``: the loop thread that owns the simulation, the action queue, the chart;
- ``sync``: the browser's 3D scene nodes of one simulation;
- ``capture``: offscreen frames (the one drawing, shared with ``springmesh grasp --video``),
  screenshots and recordings;
- ``look``: boxes, colours and framing shared by ``sync`` and ``capture``;
- ``render``: the offscreen renderer, PNG and MP4 writers.

Importing this package imports neither viser nor an engine.
"""
