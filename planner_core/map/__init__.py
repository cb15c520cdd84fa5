"""The map: building and mission models (the ``agv-building/1`` format), geometry, floor maps and the GVD (paper, Sec. II-D, III-A)."""
