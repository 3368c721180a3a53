"""The KV cache inputs and outputs of a transformer step graph: stacked or one per layer.

A step graph carries its cache in one of two layouts (docs/chain-transformer.md):

- **stacked** (what the torch export writes): `past_keys`, `past_values` (L, B, H, P, hd) in,
  `present_keys`, `present_values` (L, B, H, P+n, hd) out;
- **per layer** (what `dyadbot export` ships, `dyadbot.training.step_cache`): `past_keys_0` …
  `past_keys_{L-1}`, then `past_values_0` …, each (B, H, P, hd), and `present_keys_0` … out.
  The same graph without the split of the stacked cache into layers on the way in and the
  stacking on the way out: two fewer copies of the whole cache per call, the same numbers.
"""

from __future__ import annotations

STACKED, PER_LAYER = "stacked", "per-layer"
KINDS = ("keys", "values")


def cache_names(layout: str, n_layers: int) -> tuple[list[str], list[str]]:
    """(input names, output names) of a step graph's cache, keys before values."""
    if layout == STACKED:
        return [f"past_{k}" for k in KINDS], [f"present_{k}" for k in KINDS]
    if layout == PER_LAYER:
        return ([f"past_{k}_{i}" for k in KINDS for i in range(n_layers)],
                [f"present_{k}_{i}" for k in KINDS for i in range(n_layers)])
    raise ValueError(f"unknown cache layout {layout!r}")


def layout_of(input_names: set[str], n_layers: int) -> str | None:
    """The layout whose cache inputs a graph has, or None."""
    for layout in (STACKED, PER_LAYER):
        if set(cache_names(layout, n_layers)[0]) <= input_names:
            return layout
    return None
