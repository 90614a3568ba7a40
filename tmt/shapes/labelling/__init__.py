"""Labels for the parts of shapes that come without PartNet labels: from names, else from geometry."""
