"""Figures: data samples, poses on maps, BEV warps, training curves (PNG, matplotlib Agg)."""
