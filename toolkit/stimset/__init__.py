"""Stimulus sets: recipes, building (local processes or Dask), manifests, counterbalancing.

recipe
    :class:`~toolkit.stimset.recipe.SetRecipe`, the TOML description of a whole set.
build
    :func:`~toolkit.stimset.build.build`: deterministic, resumable, on any executor.
executors
    Local worker processes, or a Dask distributed cluster, behind one interface.
manifest
    ``manifest.json``: every file with its sha256, every seed, the recipe; :func:`verify`.
counterbalance
    Per-participant assignments (keys, training blocks, test order) taken slot by slot.
"""
