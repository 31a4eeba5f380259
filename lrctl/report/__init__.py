"""Stability reports (HTML and PDF)."""
