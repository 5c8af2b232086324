"""The analysis layer: simulation, operating points, exact linearization, the paper's secant model and
its check, the Fig. 4 loop, margins, sensitivities, the margin fit and the nonlinear frequency response."""
