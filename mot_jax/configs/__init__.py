"""Named tracker configs for `mot-jax track --config NAME` (each module has get_config())."""
