"""Reporting: the figures, the Markdown tables and the generated parts of the docs.

Everything here reads result tables (pandas) and writes files; nothing here simulates or
filters.
"""
