"""Provides the population, selection strategies, stop conditions and the farm service."""
