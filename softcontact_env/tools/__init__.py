"""Tools around the environments: ``perf`` (performance figures), ``render`` (GIF/MP4),
``surface_mesh`` (the picture's deforming surface), ``dataset`` (Minari datasets), ``zoo``
(rl-baselines3-zoo), ``io`` (atomic output)."""
