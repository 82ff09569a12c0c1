"""Airframe TOML files shipped with the package (``sil.airframe.load("os4")``)."""
