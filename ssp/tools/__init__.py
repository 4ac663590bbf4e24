"""Design and identification tools: scripts that compute parameter sets from the models (LQR gains, IMC model)."""
