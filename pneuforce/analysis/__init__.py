"""The analysis layer: simulation, operating points, exact linearization, the paper's secant model and
its check, the Fig. 4 loop, margins, sensitivities, the margin fit and the nonlinear frequency response."""

#: the integrators a simulation may run on (``simulate(..., integrator=...)``, the loadsim spec's key): their one
#: home, here where the spec schemas can read them without importing the integrators
INTEGRATORS = ("idas", "radau")
