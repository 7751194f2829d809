"""The project's scenarios and studies (TOML files), installed with the package so that the
documented commands find them from any folder (``orchestrator.paths``)."""
