"""Stable-Baselines3 training for the perching envs (to come: see ROADMAP.md)."""
