"""The session runner's parts, one job each; `study.runner` is the public facade (contract C1)."""
