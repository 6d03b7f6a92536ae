"""Is one run better than another? Scene-bootstrap intervals of mean errors and of paired differences.

Keyframes of one drive are strongly correlated (same streets, same lighting, 0.5 s apart), so the
intervals resample whole scenes, not keyframes: resampling keyframes would claim far more certainty than
15 validation drives can give.
"""

from __future__ import annotations

import numpy as np

from holo.errors import InputError

#: Fewer drives than this give a drive-bootstrap interval too narrow to mean anything.
MIN_BOOTSTRAP_SCENES = 5


def scene_bootstrap(
    values: np.ndarray, scenes: list[str] | np.ndarray, n_boot: int = 2000, seed: int = 0, level: float = 0.95
) -> tuple[float, float]:
    """Interval of the mean of ``values`` at ``level``, resampling scenes with replacement."""
    values = np.asarray(values, dtype=float)
    if len(values) != len(scenes) or not len(values):
        raise InputError(f"{len(values)} values for {len(scenes)} scene labels")
    _, group = np.unique(np.asarray(scenes), return_inverse=True)
    sums = np.bincount(group, weights=values)
    counts = np.bincount(group).astype(float)
    rng = np.random.default_rng(seed)
    pick = rng.integers(len(sums), size=(n_boot, len(sums)))
    means = sums[pick].sum(1) / counts[pick].sum(1)
    alpha = (1.0 - level) / 2
    lo, hi = np.quantile(means, [alpha, 1.0 - alpha])
    return float(lo), float(hi)


def paired_difference(a: dict, b: dict, key: str = "position_m", **kw) -> dict:
    """Mean of ``a[key] - b[key]`` over the samples both evaluated (matched by token), with its interval.

    ``a`` and ``b`` are the ``samples`` sections of two evaluation reports; ``kw`` goes to
    ``scene_bootstrap``. A negative mean says ``a`` has the smaller error.
    """
    index_b = {t: i for i, t in enumerate(b["token"])}
    pairs = [(i, index_b[t]) for i, t in enumerate(a["token"]) if t in index_b]
    if not pairs:
        raise InputError("the two evaluations share no sample")
    ia, ib = np.array(pairs).T
    diff = np.asarray(a[key], dtype=float)[ia] - np.asarray(b[key], dtype=float)[ib]
    scenes = np.asarray(a["scene"])[ia]
    lo, hi = scene_bootstrap(diff, scenes, **kw)
    return {"mean": float(diff.mean()), "lo": lo, "hi": hi, "n": len(diff), "scenes": len(set(scenes))}
