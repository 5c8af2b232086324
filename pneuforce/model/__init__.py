"""The model layer: bench parameters (validated, SI), units, the ISO 6358 flow law, the PI law, the delay,
the CasADi plant and the input signals. Nothing here imports from the layers above."""
