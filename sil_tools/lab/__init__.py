"""The flight-quality lab: scenarios, metrics, figures, robustness (issue 3)."""
