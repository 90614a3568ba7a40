"""Writers for the project's output formats (binary glTF)."""
