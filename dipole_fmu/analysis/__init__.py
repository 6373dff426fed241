"""The continuous-time reference, the controller-plant loops of a scenario, figures, and field
arrays (numpy) for tests and plots."""
