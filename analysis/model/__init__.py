"""The model: the theory's equations (the energy-balance ODE, Beverloo, Walters, Janssen), units, and the prediction for a silo."""
