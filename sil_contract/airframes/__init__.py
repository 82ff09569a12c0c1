"""Airframe TOML files shipped with the package (``sil_contract.airframe.load("os4")``)."""
