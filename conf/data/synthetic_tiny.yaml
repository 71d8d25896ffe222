# The `tiny` synthetic world: a few logs generated in seconds (tests and smoke runs).
defaults:
  - synthetic
  - _self_
name: synthetic_tiny
preset: tiny
