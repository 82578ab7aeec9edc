"""Command-line interface: ``underwalk COMMAND ...`` (thin layer over the library)."""
