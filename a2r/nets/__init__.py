"""The paper's three nets, one module each; every net exposes its config with defaults."""
