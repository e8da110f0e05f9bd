"""Figures and reports (matplotlib, imported only by the commands that draw)."""
