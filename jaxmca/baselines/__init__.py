"""Baseline MCAs to compare the learned one with: zero motion (the platform held at neutral) now;
classical washout and NMPC next. Each runs through the same platform model."""
