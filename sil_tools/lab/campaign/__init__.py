"""Robustness campaigns: dispersions x scenarios x controllers, seeded by run index, locally
or on Ray (``sil lab campaign``, ``sil lab replay``; docs/model.md "Robustness campaigns")."""
