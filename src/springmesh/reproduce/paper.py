"""The paper's published numbers (Sellart et al. 2026, section 4), as data."""

from __future__ import annotations

RESOLUTIONS = (5, 10, 20, 40, 50)
CUBE_EDGES = (1.0, 2.0, 4.0, 8.0)
CUBE_MASSES = (1.0, 5.0, 10.0)
MESH_SIZE = 20.0  # m, B = H
K = 10.0  # N/m, diagonals sqrt(2) * K

# Tables 2 (Spring Joint) and 4 (Configurable Joint): 10 kg cube, D_mean [m] per
# resolution (cells per side) and cube edge [m].
TABLE2_D_MEAN = {
    5: (1.399, 1.384, 1.383, 1.368),
    10: (0.834, 0.823, 0.811, 0.764),
    20: (0.603, 0.605, 0.595, 0.552),
    40: (0.553, 0.551, 0.543, 0.506),
    50: (0.563, 0.560, 0.554, 0.516),
}
TABLE2_K_EQ = {
    5: (70.115, 70.860, 70.932, 71.700),
    10: (117.630, 119.167, 120.904, 128.403),
    20: (162.557, 162.143, 164.897, 177.800),
    40: (177.439, 177.879, 150.582, 193.769),  # 150.582 as printed (m g / 0.543 = 180.7)
    50: (174.290, 175.118, 177.199, 190.004),
}
TABLE4_D_MEAN = {
    5: (1.092, 1.087, 1.087, 0.993),
    10: (1.079, 1.042, 1.006, 0.816),
    20: (1.442, 1.458, 1.422, 1.200),
    40: (1.667, 1.692, 1.708, 1.664),
    50: (1.719, 1.736, 1.744, 1.693),
}
TABLE4_K_EQ = {
    5: (89.834, 90.218, 90.276, 98.758),
    10: (90.935, 94.175, 97.521, 120.201),
    20: (68.041, 67.303, 69.001, 81.726),
    40: (58.860, 57.963, 57.421, 58.960),
    50: (57.055, 56.508, 56.238, 57.953),
}
# Tables 3 (SJ) and 5 (CJ): per load, means over resolutions 10..50 and all cube edges.
# load [kg]: (F_c [N], D_mean [m], K_mean [N/m], increase of K over 1 kg [%])
TABLE3 = {1.0: (9.81, 0.199, 53.57, 0.0), 5.0: (49.05, 0.395, 125.11, 133.0),
          10.0: (98.10, 0.621, 162.49, 203.0)}  # fmt: skip
TABLE5 = {1.0: (9.81, 0.324, 47.62, 0.0), 5.0: (49.05, 0.94, 60.18, 26.0),
          10.0: (98.10, 1.44, 71.87, 51.0)}  # fmt: skip
# Table 1: resources of a 6x7 grid and a 6x7 beehive.
TABLE1 = {"grid": (56, 181, 8), "beehive": (28, 63, 6)}  # nodes, links, connectivity
