"""The lockstep node graph in one process (docs/architecture.md, batch engine)."""
