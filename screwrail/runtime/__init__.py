"""Distributed runtime: node framework, `screwrail run <service>`, `screwrail up`, supervisor.

See docs/runtime.md. Nothing here does math: nodes decode, call a core, encode, publish.
"""
