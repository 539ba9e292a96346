"""Provides the headless PyBullet evaluation and the worker processes."""
