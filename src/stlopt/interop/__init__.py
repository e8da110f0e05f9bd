"""Bridges to other STL libraries' formula objects (stlpy: `stlopt.interop.stlpy`)."""
