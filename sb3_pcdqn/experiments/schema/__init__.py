"""The config schema: checks, the learner registry, the typed run and its resolver, grid files, safe YAML."""
