"""Pieces shared by the built-in learned methods (torch layers, the training loop)."""
