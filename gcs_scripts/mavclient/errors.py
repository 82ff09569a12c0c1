"""The failures a flight step reports: one-line reasons shown to the user."""


class FlightError(Exception):
    """A flight step failed; the message is the one-line reason shown to the user."""


class StepTimeout(FlightError):
    """A bounded wait ran out (its own limit, not the overall --timeout)."""
