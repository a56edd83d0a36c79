"""Gymnasium environments of perch_gym."""
