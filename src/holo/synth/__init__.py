"""Synthetic driving worlds from OSM, rendered with the nuScenes rig and written as a nuScenes dataset."""
