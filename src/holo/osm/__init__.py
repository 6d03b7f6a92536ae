"""OpenStreetMap: reading, alignment to the dataset frame, spatial index and rasterization."""
