"""The validation study: linear vs nonlinear vs thesis."""
